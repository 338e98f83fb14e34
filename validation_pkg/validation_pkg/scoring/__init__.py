"""The offline scorer: read a recording, associate by stamp, score, report and plot."""
from validation_pkg.scoring.evaluate import PAPER_TABLE3, ScoreOptions
from validation_pkg.scoring.metrics import DerivativeOptions
from validation_pkg.scoring.report import format_table3
from validation_pkg.scoring.score import score_bag, ScoreResult

__all__ = ['PAPER_TABLE3', 'DerivativeOptions', 'ScoreOptions', 'ScoreResult', 'format_table3',
           'score_bag']
