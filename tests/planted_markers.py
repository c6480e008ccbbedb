"""A test module with markers missing on purpose, which tests/test_markers.py copies into a folder of its own
(as test_planted.py) to see its check find them; not collected here (its name does not start with test_)."""

import subprocess

import pytest

from conftest import ServerProcess, starts


@pytest.fixture
def unmarked(tmp_path):
    yield ServerProcess(tmp_path).start()


@pytest.fixture
@starts("live")
def marked(tmp_path):
    yield ServerProcess(tmp_path).start()


def helper(tmp_path):
    return ServerProcess(tmp_path).start()


def test_through_an_unmarked_fixture(unmarked):
    pass


def test_through_a_marked_fixture(marked):
    pass


def test_in_its_body_through_a_helper(tmp_path):
    helper(tmp_path)


@pytest.mark.live
def test_marked_in_its_body(tmp_path):
    helper(tmp_path)


def test_docker():
    subprocess.run(["docker", "info"])


def test_pure():
    pass
