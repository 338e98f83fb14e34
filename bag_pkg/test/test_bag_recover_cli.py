"""recover_bag on the command line: repairs a killed writer's bag; one-line errors, exit 1."""
from pathlib import Path
import subprocess
import sys

from bag_pkg import recover_cli
from bag_pkg.writer import BagWriter
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader

RECOVER = Path(sys.executable).parent / 'recover_bag'
POSE_CDR = bytes([0, 1, 0, 0]) + bytes(8) + (1).to_bytes(4, 'little') + bytes(4) + bytes(56)


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(RECOVER), *args], capture_output=True, text=True, timeout=60)


def test_recovers_an_unfinished_bag(tmp_path: Path):
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/pose', 'geometry_msgs/msg/PoseStamped')
    for i in range(25):
        writer.write('/pose', POSE_CDR, 1000 + i)
    writer.flush()
    for i in range(5):   # still in the open chunk when the "kill" comes: lost
        writer.write('/pose', POSE_CDR, 2000 + i)
    # No close(): the state a SIGKILL leaves.
    result = run(str(tmp_path / 'bag'))
    assert result.returncode == 0, result.stderr
    assert 'recovered 25 messages' in result.stdout
    with RosbagsReader(tmp_path / 'bag') as reader:
        assert reader.message_count == 25
    again = run('--quiet', str(tmp_path / 'bag'))
    assert again.returncode == 0 and again.stdout == ''


def test_errors_are_one_line_and_exit_1(tmp_path: Path):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk_0.mcap').write_text('no mcap here')
    for target, word in ((tmp_path / 'missing', 'does not exist'),
                         (tmp_path / 'empty', 'no .mcap'),
                         (tmp_path / 'junk', 'not an MCAP')):
        result = run(str(target))
        assert result.returncode == 1
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0]
        assert lines[0].startswith('recover_bag: error: ')


def test_help_and_version():
    result = run('--help')
    assert result.returncode == 0 and 'metadata.yaml' in result.stdout
    result = run('--version')
    assert result.returncode == 0 and result.stdout.startswith('recover_bag ')


def test_ctrl_c_exits_130(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                          tmp_path: Path):
    def interrupted(path: str) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(recover_cli, 'recover_bag', interrupted)
    assert recover_cli.main([str(tmp_path)]) == 130
    assert capsys.readouterr().err.strip() == 'recover_bag: interrupted'
