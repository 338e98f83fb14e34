"""run_pipeline's --min-frames rule with several instruments: each judged on its visible frames."""
from __future__ import annotations

from validation_pkg.pipeline.run_checks import frames_verdict, instruments_frames_verdict


def _block(psm1: tuple[int, int], psm2: tuple[int, int]) -> dict:
    """Return score.json's instruments block with (frames_visible, missed_visible) each."""
    return {'names': ['PSM1', 'PSM2'], 'per_instrument': {
        name: {'frames_visible': visible, 'missed_visible': missed, 'frames_hidden': 60}
        for name, (visible, missed) in (('PSM1', psm1), ('PSM2', psm2))}}


def test_both_tracked_on_their_visible_frames_pass():
    # bimanual_suture as measured: PSM1 433 visible frames, 14 without an estimate; PSM2
    # 541 and 18. Its PSM1 has 466 matched of 600 published (77.7 %): the one-instrument rule
    # would fail the run, the band being hidden on purpose on the others.
    assert instruments_frames_verdict(_block((433, 14), (541, 18)), 0.95) is None
    assert frames_verdict(466, 600, 0.95) is not None


def test_an_untracked_instrument_fails_and_is_named():
    verdict = instruments_frames_verdict(_block((433, 14), (541, 541)), 0.95)
    assert verdict is not None
    assert verdict.startswith('PSM2: only 0 of 541 frames') and 'PSM1' not in verdict
    assert verdict.endswith('--min-frames asks for 95 % per instrument')


def test_the_fraction_is_per_instrument_at_its_boundary():
    assert instruments_frames_verdict(_block((100, 5), (100, 5)), 0.95) is None
    assert 'PSM1: only 94 of 100' in instruments_frames_verdict(_block((100, 6), (100, 0)), 0.95)


def test_a_never_visible_instrument_is_passed_over_and_missing_counts_fail():
    assert instruments_frames_verdict(_block((433, 14), (0, 0)), 0.95) is None
    block = _block((433, 14), (541, 18))
    block['per_instrument']['PSM2']['frames_visible'] = None
    assert 'PSM2: the score has no visibility counts' in instruments_frames_verdict(block, 0.95)
