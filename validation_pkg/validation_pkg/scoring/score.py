"""score_bag: a recording in, score.json, report.md and plots out."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import time
from typing import Any

from validation_pkg.errors import ScoringError
from validation_pkg.scoring.bag_input import read_scoring_inputs, Topics
from validation_pkg.scoring.evaluate import evaluate, Evaluation, ScoreOptions
from validation_pkg.scoring.filtered import score_filtered
from validation_pkg.scoring.instruments import append_report_section, score_other_instruments
from validation_pkg.scoring.paper_preset import score_paper_preset
from validation_pkg.scoring.report import format_table3, write_report_md, write_score_json
from validation_pkg.scoring.sources import mixed_source_warnings, publisher_warnings


@dataclass
class ScoreResult:
    """What score_bag produced: the scores, the files written and the time each step took."""

    scores: dict[str, Any]
    evaluation: Evaluation
    out_dir: Path | None
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    read_s: float = 0.0
    total_s: float = 0.0
    bag_bytes: int = 0

    def table3(self) -> str:
        """Return Table III as text."""
        return format_table3(self.scores)


def score_bag(path: str | Path, out_dir: str | Path | None = None,
              options: ScoreOptions = ScoreOptions(), topics: Topics = Topics()) -> ScoreResult:
    """
    Score a recording: associate estimate and truth by stamp, compute R^2 and errors.

    :param path: the bag directory (or its .mcap file).
    :param out_dir: where score.json, report.md and the plots go; None writes nothing.
    :raises ScoringError: naming the problem (missing path, not a bag, missing topic, no
        overlapping stamps, unwritable output folder).
    """
    start = time.perf_counter()
    inputs = read_scoring_inputs(path, topics, show_progress=options.show_progress)
    read_s = time.perf_counter() - start
    evaluation = evaluate(inputs, options)
    scores = evaluation.scores
    # The tracker's filtered output (its status topic) and the paper's published preset.
    scores['filtered'] = score_filtered(path, evaluation.series, topics.status)
    scores['paper_preset'] = score_paper_preset(evaluation.series)
    scores['bag'] = str(path)
    # Poses from two sources (two pipelines in one domain) make the score meaningless.
    mixed = mixed_source_warnings({topics.truth: inputs.truth.t_ns,
                                   topics.estimate: inputs.estimate.t_ns})
    # The recorder's publisher records (none in another tool's bag): two GIDs on a topic.
    end_ns = max([int(s.log_ns.max()) for s in (inputs.truth, inputs.estimate) if len(s)],
                 default=0)
    two = publisher_warnings(path, [topics.truth, topics.estimate, topics.camera_info,
                                    topics.image], end_ns)
    mixed = two + mixed
    scores['valid'] = not mixed
    scores['invalid_reasons'] = mixed
    scores['warnings'] = mixed + list(scores.get('warnings', []))
    if topics == Topics():
        # A recording of several instruments: each scored, pooled, swaps counted (additive:
        # the keys above stay PSM1's).
        block = score_other_instruments(path, scores, evaluation.series, options, out_dir,
                                        inputs.image_size, score_bag)
        if block is not None:
            scores['instruments'] = block
    files: list[Path] = []
    if out_dir is not None:
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
            plots = []
            if options.plots:
                # matplotlib only when plotting: importing it at the top made
                # 'score_bag --help' take 0.9-1.3 s instead of 0.3 s (and --no-plots runs).
                from validation_pkg.scoring.metrics_3d import write_plots_3d
                from validation_pkg.scoring.plots import write_plots
                plots = write_plots(evaluation.series, out, inputs.image_size,
                                    options.derivatives)
                plots += write_plots_3d(evaluation.series_3d, out)
            files += plots
            files.append(write_score_json(out / 'score.json', scores))
            files.append(write_report_md(out / 'report.md', scores, str(path),
                                         [str(p) for p in plots]))
            if 'instruments' in scores:
                append_report_section(out / 'report.md', scores['instruments'])
        except OSError as exc:
            raise ScoringError(f'cannot write the outputs to {out}: {exc.strerror or exc}') \
                from None
    return ScoreResult(scores=scores, evaluation=evaluation,
                       out_dir=Path(out_dir) if out_dir is not None else None, files=files,
                       warnings=list(scores.get('warnings', [])), read_s=read_s,
                       total_s=time.perf_counter() - start, bag_bytes=inputs.bag_bytes)
