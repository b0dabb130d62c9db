"""node_runtime: the opt-in memory trace and the periodic malloc_trim of every node."""
import pytest


def test_memory_trace_only_for_the_nodes_named(tmp_path, monkeypatch):
    """Off unless the node is listed; on, it writes periodic reports naming the sites that grew."""
    import time
    import tracemalloc
    from formation_control import node_runtime
    env = {node_runtime.MEMORY_TRACE_DIR_ENV: str(tmp_path), node_runtime.MEMORY_TRACE_NODES_ENV: 'local_planner'}
    assert node_runtime.start_memory_trace('leader', env) is None
    assert node_runtime.start_memory_trace('local_planner', {}) is None
    monkeypatch.setattr(node_runtime, 'MEMORY_TRACE_PERIOD_S', 0.05)
    kept = []
    thread = node_runtime.start_memory_trace('local_planner', env)
    try:
        for _ in range(100):
            kept.append(bytearray(64 * 1024))  # 6.4 MiB over 1 s, from this line
            time.sleep(0.01)
        report = next(tmp_path.glob('local_planner-*.txt')).read_text()
    finally:
        tracemalloc.stop()
        thread.join(timeout=2.0)
    assert report.count('--- wall') >= 3 and 'traced' in report
    sites = [line.split('blocks', 1)[1].strip() for line in report.splitlines() if 'blocks' in line]
    assert any(site.startswith('test_node_runtime.py') for site in sites)  # the allocating line comes first
    assert not thread.is_alive()


def _heap_pinned_by_its_top(libc, mib: int = 40):
    """Free ``mib`` MiB of resident heap blocks below a live one (glibc trims only the heap top on free);
    return the live block."""
    size = 100 * 1024  # below glibc's 128 KiB mmap threshold: heap blocks
    blocks = [libc.malloc(size) for _ in range(mib * 10)]
    for b in blocks:
        libc.memset(b, 1, size)  # resident
    for b in blocks[:-1]:
        libc.free(b)  # the last block pins the heap top: nothing is trimmed on free
    return blocks[-1]


def _libc_and_rss():
    import ctypes
    libc = ctypes.CDLL('libc.so.6')
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]

    def rss_anon_mib():
        for line in open('/proc/self/status'):
            if line.startswith('RssAnon'):
                return int(line.split()[1]) / 1024
    return libc, rss_anon_mib


def test_malloc_trim_gives_freed_heap_pages_back(monkeypatch):
    """40 MiB freed below a live block stay resident (glibc trims only the heap top) until the thread trims."""
    import time
    from formation_control import node_runtime
    assert node_runtime.start_malloc_trim({node_runtime.MALLOC_TRIM_PERIOD_ENV: '0'}) is None
    for bad in ('soon', '-1', 'nan'):
        with pytest.raises(node_runtime.ConfigError, match=node_runtime.MALLOC_TRIM_PERIOD_ENV):
            node_runtime.start_malloc_trim({node_runtime.MALLOC_TRIM_PERIOD_ENV: bad})
    libc, rss_anon_mib = _libc_and_rss()
    pin = _heap_pinned_by_its_top(libc)
    before = rss_anon_mib()
    monkeypatch.setattr(node_runtime, 'MALLOC_TRIM_PERIOD_S', 0.05)
    thread = node_runtime.start_malloc_trim({})
    try:
        assert thread is not None and thread.daemon
        time.sleep(0.5)
        assert rss_anon_mib() < before - 20.0
    finally:
        libc.free(pin)


def test_release_freed_heap_gives_pages_back_at_once():
    """What the planners call after a replan: the same 40 MiB go back in the call, no thread, no wait."""
    from formation_control import node_runtime
    libc, rss_anon_mib = _libc_and_rss()
    pin = _heap_pinned_by_its_top(libc)
    try:
        before = rss_anon_mib()
        assert node_runtime.release_freed_heap() is True
        assert rss_anon_mib() < before - 20.0
    finally:
        libc.free(pin)


def _spin_failing(monkeypatch, shut_down_first: bool):
    """Run run_node with rclpy.spin replaced by one that raises as take_message does at shutdown."""
    import rclpy
    from rclpy.node import Node
    from formation_control import node_runtime

    def spin(node):
        if shut_down_first:
            rclpy.shutdown()  # what the SIGINT handler does before the executor's take fails
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    monkeypatch.setattr(node_runtime.rclpy, 'spin', spin)
    monkeypatch.setattr(node_runtime, 'start_memory_trace', lambda name: None)
    monkeypatch.setattr(node_runtime, 'start_malloc_trim', lambda: None)
    node_runtime.run_node('probe', lambda: Node('probe_node'), ['probe', '--ros-args', '-p', 'use_sim_time:=false'])


def test_a_take_error_after_shutdown_is_a_clean_stop(monkeypatch):
    _spin_failing(monkeypatch, shut_down_first=True)  # returns: exit code 0, no traceback


def test_a_take_error_while_running_still_fails(monkeypatch):
    import rclpy
    with pytest.raises(RuntimeError, match='Unable to convert'):
        _spin_failing(monkeypatch, shut_down_first=False)
    assert not rclpy.ok()  # run_node shut the context down on its way out
