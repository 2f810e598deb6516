"""erti.io is the bottom layer: importing every file format pulls in nothing above it."""

from __future__ import annotations

import subprocess
import sys

# erti._numba_cache: the package's import-time cache check (standard library only)
ALLOWED = {"erti", "erti._numba_cache", "erti._version", "erti.constants", "erti.errors",
           "erti.irf", "erti.limits", "erti.measurement", "erti.scene"}  # fmt: skip


def test_io_imports_nothing_above_it():
    code = (
        "import sys\n"
        "import erti.io.hdf5, erti.io.mat, erti.io.mesh, erti.io.samples, erti.io.read\n"
        "import erti.io.result_json, erti.io.structured, erti.io.files, erti.io.atomic\n"
        "import erti.io.reference2020\n"
        "print(' '.join(m for m in sys.modules if m.startswith('erti')"
        " and not m.startswith('erti.io')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert set(done.stdout.split()) <= ALLOWED


def test_old_import_paths_still_work():
    from erti.export import facet_quads, room_mesh, write_ply
    from erti.io.reference2020 import read_reference_reconstruction
    from erti.mesh import facet_quads as quads
    from erti.reconstruction import FRAME_DESCRIPTION

    assert quads is facet_quads and callable(room_mesh) and callable(write_ply)
    assert read_reference_reconstruction.__module__ == "erti.reference2020"
    assert "y=0" in FRAME_DESCRIPTION
