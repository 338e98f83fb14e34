"""
What run_pipeline checks before it starts and decides after it ended; no rclpy here.

- `check_arguments`: every value a user gives, refused in one line each before any node
  starts (the nodes would otherwise refuse them only after seconds, leaving an empty bag).
- `check_out_dir`: an output folder is new, empty, or one of run_pipeline's own finished runs
  is never overwritten (`--force` allows an unrelated folder with files).
- Domains: the range run_pipeline picks from when the user set no ``ROS_DOMAIN_ID``.
- `bag_state`: finished, unfinished (with the `recover_bag` command) or missing.
- `frames_verdict`: the `--min-frames` rule on the scored frames; `instruments_frames_verdict`
  the same rule per instrument of a recording with several (score.json's `instruments`).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import shlex
from typing import Any

from validation_pkg.errors import PipelineError

# Fast DDS maps a domain to UDP ports 7400 + 250 * domain + offsets: 232 is the highest id
# whose ports fit in 16 bits. Domains 215..232 also stay above Linux's ephemeral port range
# (32768..60999, `ip_local_port_range`), where 102..214 may collide with other sockets; the
# test suite keeps to 1..200 (conftest.py). run_pipeline picks its default domain here.
MAX_DOMAIN_ID = 232
DEFAULT_DOMAIN_RANGE = range(215, MAX_DOMAIN_ID + 1)
MAX_SEED = 2**31 - 1
# Longest run accepted, in sim seconds (a day): beyond it a typo, not an experiment.
MAX_DURATION_S = 86400.0
DEFAULT_MIN_FRAMES = 0.95
RUN_FILES = ('score.json', 'report.md', 'run.json')


def check_arguments(args: argparse.Namespace) -> None:
    """
    Refuse a value no node would take, before anything starts.

    :raises PipelineError: naming the option, the value and what is allowed.
    """
    duration = getattr(args, 'duration', 0.0)
    if not (math.isfinite(duration) and 0.0 <= duration <= MAX_DURATION_S):
        raise PipelineError(f'--duration must be a number of seconds in [0, {MAX_DURATION_S:g}] '
                            f"(0: the scenario's duration), got {duration}")
    seed = getattr(args, 'seed', None)
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise PipelineError(f'--seed must be in [0, {MAX_SEED}], got {seed}')
    domain = getattr(args, 'domain_id', None)
    if domain is not None and not 0 <= domain <= MAX_DOMAIN_ID:
        raise PipelineError(f'--domain-id must be in [0, {MAX_DOMAIN_ID}] (the highest id whose '
                            f'Fast DDS ports fit), got {domain}')
    timeout = getattr(args, 'timeout', None)
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise PipelineError(f'--timeout must be a positive number of seconds, got {timeout}')
    rtf = getattr(args, 'real_time_factor', None)
    if rtf is not None and not (math.isfinite(rtf) and rtf >= 0):
        raise PipelineError(f'--real-time-factor must be a finite number >= 0, got {rtf}')
    min_frames = getattr(args, 'min_frames', DEFAULT_MIN_FRAMES)
    if not (math.isfinite(min_frames) and 0.0 <= min_frames <= 1.0):
        raise PipelineError(f'--min-frames must be a fraction in [0, 1], got {min_frames}')


def environment_domain(value: str | None) -> int | None:
    """
    Return the user's ``ROS_DOMAIN_ID``, None when unset or empty.

    :raises PipelineError: it is set but not a domain id.
    """
    if value is None or not value.strip():
        return None
    try:
        domain = int(value)
    except ValueError:
        raise PipelineError(f'ROS_DOMAIN_ID={value!r} is not a whole number') from None
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise PipelineError(f'ROS_DOMAIN_ID={domain} is outside [0, {MAX_DOMAIN_ID}]')
    return domain


def check_out_dir(out_dir: Path, force: bool) -> None:
    """
    Refuse an output folder that would overwrite something.

    A bag in it is never overwritten (not even with --force: choose another folder); a folder
    with other files is refused unless --force, since score.json, report.md, run.json and the
    plots would replace files of the same names.

    :raises PipelineError: naming the folder and what is in the way.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise PipelineError(f'--out {out_dir} is a file, not a folder')
    bag_dir = out_dir / 'bag'
    if bag_dir.exists():
        raise PipelineError(f'{bag_dir} exists already: choose another --out')
    if out_dir.is_dir():
        present = sorted(p.name for p in out_dir.iterdir())
        if present and not force:
            shown = ', '.join(present[:5]) + (' ...' if len(present) > 5 else '')
            raise PipelineError(f'--out {out_dir} holds files already ({shown}): choose an '
                                'empty or new folder, or --force to write beside them')


@dataclass(frozen=True)
class BagState:
    """What a run left in its bag folder."""

    finished: bool
    exists: bool
    message: str


def bag_state(bag_dir: Path) -> BagState:
    """Return whether the bag is finished, and what to do when it is not."""
    if (bag_dir / 'metadata.yaml').is_file():
        return BagState(True, True, f'the bag {bag_dir} is finished')
    if bag_dir.is_dir() and any(bag_dir.glob('*.mcap')):
        return BagState(False, True, f'the bag {bag_dir} is NOT finished (no metadata.yaml): '
                                     f'recover it with `recover_bag {shlex.quote(str(bag_dir))}`')
    return BagState(False, False, f'no bag was written ({bag_dir} holds no recording)')


def frames_verdict(matched: int, published: int | None, min_fraction: float,
                   what: str = 'matched with a truth and an estimate') -> str | None:
    """
    Return why too few frames made it, None when enough did.

    :param matched: frames with an estimate and a truth in the score (or recorded images).
    :param published: frames the simulator published (None: unknown, then not judged).
    :param what: what `matched` counts, for the message.
    """
    if published is None or published <= 0:
        return None
    if matched < min_fraction * published:
        return (f'only {matched} of {published} published frames '
                f'({100.0 * matched / published:.1f} %) were {what}; --min-frames asks for '
                f'{100.0 * min_fraction:.0f} %')
    return None


def instruments_frames_verdict(instruments: dict[str, Any], min_fraction: float
                               ) -> str | None:
    """
    Return why too few frames of some instrument made it, None when enough did for each.

    With several instruments each band is hidden on some frames by design (behind the other,
    out of view), so the published frames are no measure: each instrument is judged on the
    frames where its band is at least half visible (its visibility mask: score.json's
    ``frames_visible``), of which at least min_fraction must carry its estimate (those not
    in ``missed_visible``). An instrument never visible cannot be judged and is passed over;
    one without visibility counts is a failure (nothing shows it was tracked).

    :param instruments: score.json's ``instruments`` block.
    """
    problems = []
    for name, p in (instruments.get('per_instrument') or {}).items():
        visible, missed = p.get('frames_visible'), p.get('missed_visible')
        if visible is None or missed is None:
            problems.append(f'{name}: the score has no visibility counts')
            continue
        answered = int(visible) - int(missed)
        if visible > 0 and answered < min_fraction * visible:
            problems.append(f'{name}: only {answered} of {visible} frames with its band at '
                            f'least half visible ({100.0 * answered / visible:.1f} %) had an '
                            'estimate')
    if not problems:
        return None
    return (f'{"; ".join(problems)}; --min-frames asks for {100.0 * min_fraction:.0f} % per '
            'instrument')


def exit_code_for_signal(signum: int) -> int:
    """Return the shell's exit code of a process ended by a signal (128 + its number)."""
    return 128 + int(signum)
