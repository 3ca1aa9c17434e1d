"""Fixtures of the blackboard tests: a mesh around an in-process router, a raw zenoh client."""

from __future__ import annotations

import itertools

import pytest
import zenoh

from blackboard.config import build_config
from blackboard.mesh import Mesh

_missions = itertools.count()


@pytest.fixture
def mesh():
    """Blackboard nodes of a fresh mission around an in-process router."""
    with Mesh(f"t{next(_missions)}") as m:
        yield m


@pytest.fixture
def raw(mesh):
    """A plain zenoh client session on the mesh, for hand-made (bad) records."""
    conf, _ = build_config("client", (mesh.endpoint,), ())
    s = zenoh.open(conf)
    yield s
    s.close()
