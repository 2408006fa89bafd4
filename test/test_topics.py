"""The one topic table (cdsm_ros.topics.TOPICS) against the README and the running nodes."""

from pathlib import Path
import re

from geometry_msgs.msg import PointStamped, PoseStamped

from cdsm_ros.topics import SUITE_TOPICS, TOPICS

README = Path(__file__).resolve().parents[1] / 'README.md'
TWIN = README.parent / 'config' / 'twin.yaml'       # the suite with a twin: every node
# | `name` (sub) | pkg/Type | node | content |
ROW = re.compile(r'^\| `([^`~]+)`( \(sub\))? \| ([\w]+)/(\w+) \| (\w+) \|')


def _readme_rows():
    text = README.read_text()
    section = text[text.index('## Interfaces'):]
    section = section[:section.index('\n## ', 1)]
    return [m.groups() for m in map(ROW.match, section.splitlines()) if m]


def test_every_readme_topic_row_is_in_the_table():
    rows = [r for r in _readme_rows() if not r[0].startswith('/tf')]
    assert rows, 'no topic rows found in the README Interfaces table'
    table = {t.name: t for t in TOPICS}
    for name, sub, package, message, node in rows:
        assert name in table, f'README topic {name!r} is not in cdsm_ros.topics.TOPICS'
        topic = table[name]
        assert topic.msg_type == f'{package}/msg/{message}', name
        ends = topic.subscribers if sub else topic.publishers
        assert node in ends, (f'README: {node} {"subscribes" if sub else "publishes"} '
                              f'{name}; TOPICS says {ends}')


def test_every_table_topic_is_in_the_readme():
    names = {r[0] for r in _readme_rows()}
    missing = [t.name for t in TOPICS if t.name not in names]
    assert not missing, f'topics without a README Interfaces row: {missing}'
    assert list(SUITE_TOPICS) == [t.name for t in TOPICS]


def test_the_running_suite_publishes_and_subscribes_as_the_table_says(ros):
    nodes = ros.suite('topics', twin=str(TWIN))     # spinning: lazy subscriptions follow
    probe = ros.node('topics_probe')

    def absolute(name):
        return name if name.startswith('/') else '/' + name

    def graph(node, kind):
        get = (probe.get_publisher_names_and_types_by_node if kind == 'pub'
               else probe.get_subscriber_names_and_types_by_node)
        try:
            return {n: set(t) for n, t in get(node, '/')}
        except Exception:          # the node is not discovered yet
            return {}
    names = {n.get_name() for n in nodes}
    wanted = [(node, kind, absolute(t.name), t.msg_type) for t in TOPICS
              for kind, ends in (('pub', t.publishers), ('sub', t.subscribers))
              for node in ends if node in names]
    lazy = [(node, 'sub', absolute(t.name), t.msg_type) for t in TOPICS
            for node in t.lazy]
    assert wanted and lazy and all(w in wanted for w in lazy)

    def missing(among):
        return [w for w in among if w[3] not in graph(w[0], w[1]).get(w[2], set())]
    ros.spin_until(lambda: not missing(set(wanted) - set(lazy)), 10,
                   'every topic of the table in the graph')
    # At rest (nothing listens to the kinematics, no tip target) the lazy ones are not
    # taken; a tip_pose subscriber and a tip target make their nodes take them.
    assert missing(lazy) == lazy
    probe.create_subscription(PoseStamped, 'tip_pose', lambda m: None, 10)
    target = probe.create_publisher(PointStamped, 'tip_target', 10)
    msg = PointStamped()
    msg.header.frame_id, msg.point.z = 'cdsm_base', 0.08
    ros.spin_until(lambda: target.publish(msg) or not missing(lazy), 10,
                   'the lazy subscriptions taken')
