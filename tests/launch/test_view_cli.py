"""Bad input to the view's commands: exit 2 naming the flag or the missing file."""

import socket

from shoal.launch import cli


def busy_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s, s.getsockname()[1]


def test_view_of_a_directory_without_run_mcap_names_it(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path)]) == 2
    assert f"{tmp_path / 'run.mcap'}: no such file" in capsys.readouterr().err


def test_view_of_a_directory_without_scenario_json_names_it(tmp_path, capsys):
    (tmp_path / "run.mcap").write_bytes(b"")
    assert cli.main(["view", str(tmp_path)]) == 2
    assert f"{tmp_path / 'scenario.json'}: no such file" in capsys.readouterr().err


def test_run_view_on_a_port_in_use_names_the_port_and_starts_nothing(tmp_path, capsys):
    sock, port = busy_port()
    with sock:
        code = cli.main(["run", "paper-blender-6", "--inproc", "--view", "--view-port",
                         str(port), "--out", str(tmp_path / "r")])
    assert code == 2
    err = capsys.readouterr().err
    assert f"--view-port {port}" in err and "in use" in err
    assert not (tmp_path / "r").exists()  # refused before the run began


def test_view_port_without_view_and_a_bad_port_are_refused(tmp_path, capsys):
    assert cli.main(["run", "paper-blender-6", "--inproc", "--view-port", "8000",
                     "--out", str(tmp_path / "a")]) == 2
    assert "--view-port needs --view" in capsys.readouterr().err
    assert cli.main(["run", "paper-blender-6", "--inproc", "--view", "--view-port", "70000",
                     "--out", str(tmp_path / "b")]) == 2
    assert "--view-port 70000" in capsys.readouterr().err


def test_the_server_picks_a_free_port_when_none_is_asked(tmp_path):
    from shoal.launch.view.server import ViewServer

    sock, port = busy_port()
    with sock, ViewServer(hub=None, init={}, port=None, live=False) as a, \
            ViewServer(hub=None, init={}, port=None, live=False) as b:
        assert len({a.port, b.port, port}) == 3
        assert a.url.startswith("http://127.0.0.1:")


def test_fuzz_refuses_view_instead_of_ignoring_it(tmp_path, capsys):
    assert cli.main(["fuzz", "paper-blender-6", "--view", "--out", str(tmp_path)]) == 2
    assert "--view is not supported by shoal fuzz" in capsys.readouterr().err
