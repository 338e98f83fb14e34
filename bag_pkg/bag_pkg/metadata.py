"""
The rosbag2 ``metadata.yaml`` of a bag directory, in the version 9 layout that Jazzy writes.

The same mapping (without the top-level ``rosbag2_bagfile_information`` key) is stored as YAML
in the MCAP metadata record named ``rosbag2`` under ``serialized_metadata``, as rosbag2's MCAP
storage plugin does.
"""
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any, Dict, List, Optional

from bag_pkg.errors import BagFormatError, BagWriteError
from bag_pkg.qos import load_profiles, QosDict
from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import loads_yaml
import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
# rosbag2's storage plugins this package reads: MCAP itself, sqlite3 through rosbags.
STORAGE_IDS = ('mcap', 'sqlite3')
ROS_DISTRO = 'jazzy'


@dataclass
class TopicRecord:
    """One topic of a bag as metadata.yaml lists it."""

    name: str
    msg_type: str
    message_count: int = 0
    offered_qos_profiles: List[QosDict] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'


def build_metadata(file_name: str, topics: List[TopicRecord], start_ns: int, end_ns: int,
                   custom_data: Optional[Dict[str, str]] = None,
                   ros_distro: str = ROS_DISTRO) -> Dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping for a single-file MCAP bag."""
    count = sum(t.message_count for t in topics)
    if count == 0:
        start_ns = end_ns = 0
    duration = {'nanoseconds': max(0, end_ns - start_ns)}
    starting_time = {'nanoseconds_since_epoch': start_ns}
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': duration,
        'starting_time': starting_time,
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name,
                'type': t.msg_type,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': list(t.offered_qos_profiles),
                'type_description_hash': t.type_description_hash,
            }, 'message_count': t.message_count} for t in topics],
        # MCAP chunk compression is storage-internal: rosbag2 leaves these empty.
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': dict(starting_time),
                   'duration': dict(duration), 'message_count': count}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def dump_metadata(info: Dict[str, Any]) -> str:
    """Return the mapping as YAML text (no top-level key), as in the MCAP metadata record."""
    return yaml.safe_dump(info, sort_keys=False, default_flow_style=False)


def write_metadata_file(bag_dir: Path, info: Dict[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, then rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                          default_flow_style=False)
    try:
        with open(tmp, 'w', encoding='utf-8') as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except OSError as err:
        raise BagWriteError(f'cannot write {path}: {err.strerror or err}') from None
    return path


def read_metadata_file(path: Path) -> Dict[str, Any]:
    """Read and check a metadata.yaml; return its ``rosbag2_bagfile_information`` mapping."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as err:
        raise BagFormatError(f'cannot read {path}: {err.strerror or err}') from None
    except UnicodeDecodeError:
        raise BagFormatError(f'{path} is not a text file') from None
    try:
        data = loads_yaml(text, str(path))
    except YamlInputError as err:   # not YAML, or nested too deeply: a damaged bag
        raise BagFormatError(str(err)) from None
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagFormatError(f'{path} has no rosbag2_bagfile_information (not a rosbag2 bag)')
    if info.get('storage_identifier') not in STORAGE_IDS:
        raise BagFormatError(
            f'{path}: storage {info.get("storage_identifier")!r} is not supported (only '
            f'{" and ".join(STORAGE_IDS)})')
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not files:
        raise BagFormatError(f'{path} lists no relative_file_paths')
    return info


def storage_files(bag_dir: Path, info: Dict[str, Any]) -> List[Path]:
    """
    Return the bag's files in the order metadata.yaml lists them, each checked to exist.

    :raises BagFormatError: a path that is absolute or leads out of the bag folder (a bag's
        files stay inside it: tools that repair a bag must never write elsewhere), or missing
    """
    root = Path(bag_dir).resolve()
    files = []
    for name in info['relative_file_paths']:
        rel = Path(str(name))
        candidate = (root / rel).resolve()
        if rel.is_absolute() or candidate.parent != root:
            raise BagFormatError(f'{bag_dir}: {METADATA_FILE} names {name}, which is not a '
                                 'file of the bag folder (refused)')
        if not candidate.is_file():
            raise BagFormatError(f'{bag_dir}: {METADATA_FILE} names {name}, which is missing')
        files.append(candidate)
    return files


def topic_records(info: Dict[str, Any]) -> List[TopicRecord]:
    """Return the topics a metadata mapping lists."""
    topics = []
    for entry in info.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if not isinstance(meta, dict):
            continue
        topics.append(TopicRecord(
            name=str(meta.get('name', '')), msg_type=str(meta.get('type', '')),
            message_count=int(entry.get('message_count') or 0),
            offered_qos_profiles=load_profiles(meta.get('offered_qos_profiles')),
            type_description_hash=str(meta.get('type_description_hash') or ''),
            serialization_format=str(meta.get('serialization_format') or 'cdr')))
    return topics
