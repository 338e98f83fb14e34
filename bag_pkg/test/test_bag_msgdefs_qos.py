"""Message definitions and type hashes from the installed files; QoS profile encoding."""
from bag_pkg.errors import BagWriteError, MessageDefinitionError
from bag_pkg.msg_definitions import message_definition, msg_dependencies, type_hash
from bag_pkg.qos import dump_profiles, INFINITE_TIME, load_profiles, qos_profile, time_dict
import pytest
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

CONTRACT_TYPES = ['sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo',
                  'sensor_msgs/msg/JointState', 'geometry_msgs/msg/PoseStamped',
                  'diagnostic_msgs/msg/DiagnosticArray', 'rosgraph_msgs/msg/Clock']
DELIMITER = '=' * 80


def _sections(text: str):
    """Split a concatenated definition into (name, body) pairs; the root has name None."""
    parts = text.split('\n' + DELIMITER + '\n')
    out = [(None, parts[0])]
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        assert head.startswith('MSG: ')
        out.append((head[5:], body))
    return out


@pytest.mark.parametrize('msg_type', CONTRACT_TYPES)
def test_definition_holds_every_dependency_once_and_rosbags_parses_it(msg_type: str):
    text = message_definition(msg_type)
    sections = _sections(text)
    names = [name for name, _ in sections[1:]]
    assert len(names) == len(set(names))
    # Every type referenced anywhere is defined in a section (closure).
    for name, body in sections:
        package = (name or msg_type).split('/')[0]
        for dep in msg_dependencies(body, package):
            assert dep in names, f'{dep} used but not defined'
    # rosbags' own parser reads the concatenated text into the same fields as its store.
    types = get_types_from_msg(text, msg_type)
    store = get_typestore(Stores.ROS2_JAZZY)
    ours = [f[0] for f in types[msg_type][1]]
    theirs = [f[0] for f in store.fielddefs[msg_type][1]]
    assert ours == theirs


def test_definition_order_is_sorted_depth_first():
    sections = _sections(message_definition('geometry_msgs/msg/PoseStamped'))
    assert [name for name, _ in sections[1:]] == [
        'geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
        'std_msgs/Header', 'builtin_interfaces/Time']


@pytest.mark.parametrize('msg_type', CONTRACT_TYPES)
def test_type_hash_agrees_with_rosbags(msg_type: str):
    store = get_typestore(Stores.ROS2_JAZZY)
    assert type_hash(msg_type) == store.hash_rihs01(msg_type)


def test_unknown_types():
    with pytest.raises(MessageDefinitionError, match='not installed'):
        message_definition('no_such_pkg/msg/Thing')
    with pytest.raises(MessageDefinitionError, match='no .msg'):
        message_definition('std_msgs/msg/NoSuchType')
    with pytest.raises(MessageDefinitionError, match='form'):
        type_hash('not a type')


def test_qos_yaml_is_read_by_rosbags_and_back():
    profiles = [qos_profile(reliability='best_effort', depth=5, deadline_ns=1_500_000_000),
                qos_profile(durability='transient_local', history='unknown', depth=0)]
    text = dump_profiles(profiles)
    assert yaml.safe_load(text) == profiles
    assert load_profiles(text) == profiles
    parsed = parse_qos(text)
    assert [p.reliability.name for p in parsed] == ['BEST_EFFORT', 'RELIABLE']
    assert [p.durability.name for p in parsed] == ['VOLATILE', 'TRANSIENT_LOCAL']
    assert parsed[0].deadline.sec == 1 and parsed[0].deadline.nsec == 500_000_000
    assert parsed[1].lifespan.sec == INFINITE_TIME['sec']


def test_qos_validation_and_infinite_times():
    assert time_dict(None) == INFINITE_TIME
    assert time_dict(2**63 - 1) == INFINITE_TIME
    assert time_dict(0x7FFFFFFF * 10**9 + 5) == INFINITE_TIME
    assert time_dict(2_000_000_001) == {'sec': 2, 'nsec': 1}
    with pytest.raises(BagWriteError, match='reliability'):
        qos_profile(reliability='sometimes')
    assert dump_profiles([]) == '' and load_profiles('') == []
