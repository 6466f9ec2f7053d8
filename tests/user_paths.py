"""Helpers of the tests that walk the command line as a user does (tests/test_qa*_user_paths.py)."""

import trimesh

from pipelines.cli import main


def run(argv, capsys):
    """``kbem ARGV`` in this process: (exit code, stdout, stderr); paths may be given as Path."""
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def two_spheres_file(path, centres=((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)), radius=0.3):
    """Write two separate closed 80-face icospheres at ``centres`` (m) to the mesh file ``path``; returns it."""
    parts = []
    for c in centres:
        s = trimesh.creation.icosphere(subdivisions=1, radius=radius)
        s.apply_translation(c)
        parts.append(s)
    trimesh.util.concatenate(parts).export(path)
    return path
