"""`ros2 launch` of YAML launch files: real child processes, node discovery, signals, deaths."""
from __future__ import annotations

import os
import pathlib
import re
import signal
import sys
import time

import pytest
import yaml

from conftest import ROOT, run, wait_for

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
FIXTURES = ROOT / 'tests' / 'fixtures'
sys.path.insert(0, str(ROOT / 'tooling'))
from ros2cli_lite import launch_yaml  # noqa: E402
from ros2cli_lite.errors import CliError  # noqa: E402


def child_pids(log_path: pathlib.Path) -> dict[str, int]:
    """Return {process name: pid} from the launcher's 'process started' lines."""
    return {name: int(pid) for name, pid in
            re.findall(r'\[INFO\] \[([\w-]+)\]: process started with pid \[(\d+)\]', log_path.read_text())}


def pid_alive(pid: int) -> bool:
    """Return True if a process with this pid exists (and is not a zombie)."""
    try:
        with open(f'/proc/{pid}/stat') as handle:
            return handle.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def node_list(env: dict[str, str]) -> list[str]:
    return run([ROS2, 'node', 'list'], env, timeout=30).stdout.split()


def test_two_node_launch_sigint_stops_both(spawn, ros_env):
    launcher = spawn([ROS2, 'launch', str(FIXTURES / 'two_talkers.launch.yaml'), 'prefix:=cli'], name='launch')
    wanted = {'/cli_talker_a', '/cli_talker_b'}
    assert wait_for(lambda: wanted <= set(node_list(ros_env)), timeout=40, period=0.5), \
        launcher.log_path.read_text()
    pids = child_pids(launcher.log_path)
    assert set(pids) == {'talker_a-1', 'talker_b-1'}
    assert all(pid_alive(pid) for pid in pids.values())
    # Children run in their own process groups: SIGINT to the launcher alone must reach them.
    assert all(os.getpgid(pid) == pid for pid in pids.values())
    os.kill(launcher.pid, signal.SIGINT)
    assert launcher.wait(timeout=20) == 0
    assert wait_for(lambda: not any(pid_alive(pid) for pid in pids.values()), timeout=5), 'orphaned children'
    log = launcher.log_path.read_text()
    assert 'user interrupted with ctrl-c (SIGINT)' in log
    for name, pid in pids.items():
        assert f'[INFO] [{name}]: process has finished cleanly [pid {pid}]' in log
    assert '[talker_a-1] cli_talker_a ready' in log  # prefixed child output (output: screen)
    assert wait_for(lambda: not {'/cli_talker_a', '/cli_talker_b'} & set(node_list(ros_env)), timeout=20)


def test_package_launch_node_entities(spawn, fixture_package_env):
    """`ros2 launch PKG FILE name:=value`: node params, namespace and remap really reach the node."""
    env = fixture_package_env
    launcher = spawn([ROS2, 'launch', 'cli_fixture_pkg', 'ns_talker.launch.yaml', 'greeting:=bonjour tout'],
                     name='launch', env=env)
    result = run([ROS2, 'topic', 'echo', '--once', '/fleet/team/talk'], env, timeout=40)
    assert result.returncode == 0, result.stderr + launcher.log_path.read_text()
    assert re.fullmatch(r'data: bonjour tout \d+\n---\n', result.stdout), result.stdout
    assert wait_for(lambda: {'/fleet/team/ns_talker', '/fleet/only_if_not_second'} <= set(node_list(env)),
                    timeout=30, period=0.5)
    assert '/fleet/second_talker' not in node_list(env)
    os.kill(launcher.pid, signal.SIGINT)
    assert launcher.wait(timeout=20) == 0
    assert set(child_pids(launcher.log_path)) == {'talker-1', 'talker-2'}


def test_dead_child_is_reported_with_name_and_exit_code(spawn):
    launcher = spawn([ROS2, 'launch', str(FIXTURES / 'dying_child.launch.yaml')], name='launch')
    assert launcher.wait(timeout=30) == 1  # a child failed on its own
    log = launcher.log_path.read_text()
    pid = child_pids(launcher.log_path)['crasher-1']
    # launch's format: the command words joined by spaces, in quotes.
    assert f"[ERROR] [crasher-1]: process has died [pid {pid}, exit code 3, cmd 'python3 -c import sys; " \
           "sys.exit(3)']." in log, log
    assert '[sleeper-1] bye' in log
    assert re.search(r'\[INFO\] \[sleeper-1\]: process has finished cleanly', log)


def test_sigint_ignored_escalates_to_sigterm(spawn):
    launcher = spawn([ROS2, 'launch', str(FIXTURES / 'stubborn_child.launch.yaml')], name='launch')
    assert wait_for(lambda: 'ignoring SIGINT' in launcher.log_path.read_text(), timeout=20)
    start = time.monotonic()
    os.kill(launcher.pid, signal.SIGINT)
    assert launcher.wait(timeout=20) == 0
    assert 0.9 < time.monotonic() - start < 8.0
    log = launcher.log_path.read_text()
    assert "failed to terminate '1.0' seconds after receiving 'SIGINT', escalating to 'SIGTERM'" in log
    assert re.search(r'\[ERROR\] \[stubborn-1\]: process has died \[pid \d+, exit code -15', log), log


def test_launcher_sigterm_stops_children(spawn, ros_env):
    launcher = spawn([ROS2, 'launch', str(FIXTURES / 'two_talkers.launch.yaml')], name='launch')
    assert wait_for(lambda: len(child_pids(launcher.log_path)) == 2 and
                    'test_talker_b ready' in launcher.log_path.read_text(), timeout=20)
    pids = child_pids(launcher.log_path)
    os.kill(launcher.pid, signal.SIGTERM)
    assert launcher.wait(timeout=20) == 0
    assert not any(pid_alive(pid) for pid in pids.values())


def test_build_commands_substitutions_and_typed_params(fixture_package_env, monkeypatch):
    """The commands launch_yaml builds: -p scalars, typed temp params files, eval/env/if/unless."""
    for key, value in fixture_package_env.items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv('CLI_FIXTURE_RATE', '4')
    share = pathlib.Path(fixture_package_env['AMENT_PREFIX_PATH'].split(os.pathsep)[0]) / 'share' / 'cli_fixture_pkg'
    builder = launch_yaml.build(str(share / 'launch' / 'ns_talker.launch.yaml'), {'use_second': 'true'})
    try:
        assert [p.label for p in builder.processes] == ['talker', 'talker']
        cmd = builder.processes[0].cmd
        ros = cmd[cmd.index('--ros-args') + 1:]
        assert ros[:4] == ['-r', '__node:=ns_talker', '-r', '__ns:=/fleet/team']
        assert ['-p', 'greeting:=hi'] == ros[4:6]
        assert ['-p', 'rate:=20'] == ros[6:8]  # $(eval '$(env CLI_FIXTURE_RATE 2) * 5')
        assert ros[8] == '--params-file'
        # Consecutive list / YAML-unsafe values share one typed file; nested names become mappings.
        assert yaml.safe_load(open(ros[9])) == {'/**': {'ros__parameters': {
            'gains': [0.5, 1.5, 2.0], 'limits': {'names': ['left', 'right'], 'label': 'speed: max'}}}}
        assert ros[10:] == ['--params-file', str(share / 'config' / 'talker.yaml'), '-r', 'chatter:=talk']
        assert builder.processes[1].cmd[-4:] == ['-r', '__node:=second_talker', '-r', '__ns:=/fleet']
    finally:
        for name in builder.temp_files:
            os.unlink(name)


def test_launch_file_errors_are_one_line(fixture_package_env, tmp_path):
    bad_yaml = tmp_path / 'bad.launch.yaml'
    bad_yaml.write_text('launch:\n- node: {pkg: [unclosed\n')
    no_arg = tmp_path / 'no_arg.launch.yaml'
    no_arg.write_text('launch:\n- arg: {name: needed}\n')
    bad_eval = tmp_path / 'bad_eval.launch.yaml'
    bad_eval.write_text("launch:\n- let: {name: x, value: \"$(eval '__import__(\\\"os\\\")')\"}\n")
    group_ns = tmp_path / 'group_ns.launch.yaml'
    group_ns.write_text('launch:\n- group: {namespace: a, children: []}\n')
    int_default = tmp_path / 'int_default.launch.yaml'
    int_default.write_text('launch:\n- arg: {name: n, default: 5}\n')
    bad_remap = tmp_path / 'bad_remap.launch.yaml'
    bad_remap.write_text('launch:\n- node: {pkg: cli_fixture_pkg, exec: talker, remap: [{src: a, to: b}]}\n')
    cases = [
        (['launch', 'no_such_pkg', 'x.launch.yaml'], "Package 'no_such_pkg' not found"),
        # What the real launch_yaml parser rejects is rejected here too, so files stay portable.
        (['launch', str(group_ns)], "Unexpected key(s) found in `group`: ['namespace']"),
        (['launch', str(int_default)], "Attribute 'default' of Entity 'arg' expected to be of type 'str', got 'int'"),
        (['launch', str(bad_remap)], "Unexpected key(s) found in `remap`: ['src']"),
        (['launch', 'cli_fixture_pkg', 'missing.launch.yaml'], "file 'missing.launch.yaml' was not found"),
        (['launch', str(bad_yaml)], 'Invalid YAML in launch file'),
        (['launch', str(no_arg)], "missing required argument 'needed'"),
        (['launch', str(bad_eval)], 'Invalid $(eval) expression'),
    ]
    for args, message in cases:
        result = run([ROS2] + args, fixture_package_env, timeout=30)
        assert result.returncode == 1, (args, result)
        assert 'Traceback' not in result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (args, result.stderr)


def test_build_include_and_unscoped_group():
    builder = launch_yaml.build(str(FIXTURES / 'include_two_talkers.launch.yaml'), {'who': 'x'})
    try:
        assert [p.label for p in builder.processes] == ['talker_a', 'talker_b', 'check']
        assert '__node:=x_talker_a' in builder.processes[0].cmd
        assert builder.processes[1].cmd[-4:] == ['-r', '__node:=x_talker_b', '-r', 'chatter:=chatter_b']
        assert builder.processes[0].cmd[1] == str(FIXTURES / 'talker.py')  # $(dirname) of the included file
        assert builder.processes[2].cmd == ['python3', '-c', "print('visible False')"]
    finally:
        for name in builder.temp_files:
            os.unlink(name)


def test_respawn_until_shutdown(spawn):
    launcher = spawn([ROS2, 'launch', str(FIXTURES / 'respawn_child.launch.yaml')], name='launch')
    assert wait_for(lambda: launcher.log_path.read_text().count('[flaky-1] run') >= 3, timeout=30), \
        launcher.log_path.read_text()
    os.kill(launcher.pid, signal.SIGINT)
    assert launcher.wait(timeout=20) == 1  # the child had died on its own before the Ctrl-C
    log = launcher.log_path.read_text()
    assert log.count('process has died') >= 2 and 'exit code 2' in log
    last_pid = list(re.findall(r'process started with pid \[(\d+)\]', log))[-1]
    assert not pid_alive(int(last_pid))


def test_substitutions(monkeypatch):
    from ros2cli_lite.substitutions import SubstitutionContext, substitute
    ctx = SubstitutionContext({'x': '3', 'mode': 'sim', 'flag': 'true'}, '/a/b/file.launch.yaml')
    monkeypatch.setenv('CLI_TEST_SET', 'set value')
    monkeypatch.delenv('CLI_TEST_UNSET', raising=False)
    cases = {
        '$(var x)': '3',
        'pre-$(var x)-post': 'pre-3-post',
        "$(eval '$(var x) * 2 + 0.5')": '6.5',
        "$(eval '\\'$(var mode)\\' == \\'sim\\'')": 'True',
        "$(eval 'math.sqrt(16) if $(var x) > 2 else -1')": '4.0',
        '$(env CLI_TEST_SET)': 'set value',
        '$(env CLI_TEST_UNSET fallback)': 'fallback',
        "$(env CLI_TEST_UNSET 'two words')": 'two words',
        '$(optenv CLI_TEST_UNSET)': '',
        '$(dirname)/x': '/a/b/x',
        '$(filename)': 'file.launch.yaml',
        '$(not $(var flag))': 'false',
        '$(and $(var flag) 1)': 'true',
        '$(or false 0)': 'false',
        '$(equals $(var mode) sim)': 'true',
        '\\$(var x)': '$(var x)',
        '$(find-pkg-share std_msgs)': os.path.join(ament_share_prefix('std_msgs'), 'share', 'std_msgs'),
    }
    for text, expected in cases.items():
        assert substitute(text, ctx) == expected, text
    assert substitute('$(anon n)', ctx) == substitute('$(anon n)', ctx) != 'n'
    for bad in ('$(var nope)', '$(env CLI_TEST_UNSET)', '$(nope x)', '$(var x', "$(eval 'open(1)')",
                "$(eval '2 ** 1000')", '$(find-pkg-share no_such_pkg)'):
        with pytest.raises(CliError):
            substitute(bad, ctx)


def ament_share_prefix(package: str) -> str:
    from ros2cli_lite import ament
    return ament.package_prefix(package)


@pytest.mark.parametrize('code', [0, 4])
def test_on_exit_shutdown_ends_the_launch_with_that_exit_code(spawn, tmp_path, code):
    """`on_exit: shutdown` (launch frontend): the process ending shuts down the rest; the launcher's
    exit code follows that process (ros2cli_lite; real launch returns 0 after a Shutdown)."""
    launch_file = tmp_path / 'mission_like.launch.yaml'
    launch_file.write_text(yaml.safe_dump({'launch': [
        {'executable': {'cmd': 'python3 -c "import time; print(\'long\', flush=True); time.sleep(60)"',
                        'name': 'long_runner', 'output': 'screen'}},
        {'executable': {'cmd': f'python3 -c "import time, sys; time.sleep(1.5); sys.exit({code})"',
                        'name': 'monitor', 'output': 'screen', 'on_exit': 'shutdown'}},
    ]}))
    launcher = spawn([ROS2, 'launch', str(launch_file)], name='launch')
    start = time.monotonic()
    assert launcher.wait(timeout=30) == code
    assert time.monotonic() - start < 20  # long_runner (60 s) was stopped, not waited for
    log = launcher.log_path.read_text()
    assert f'process[monitor-1] exited with code {code} (on_exit: shutdown), shutting down' in log, log
    assert "sending signal 'SIGINT' to process[long_runner-1]" in log
    assert not any(pid_alive(pid) for pid in child_pids(launcher.log_path).values())


def test_on_exit_other_than_shutdown_is_a_one_line_error(tmp_path):
    launch_file = tmp_path / 'bad_on_exit.launch.yaml'
    launch_file.write_text("launch:\n- executable: {cmd: 'true', on_exit: restart}\n")
    with pytest.raises(CliError, match="Invalid on_exit 'restart' for 'true': expected shutdown"):
        launch_yaml.build(str(launch_file), {})
