"""`simulate --log` on a full disk: one error line, no partial file, no crash (issue 16)."""

import subprocess
import sys

SCRIPT = """
import resource, signal, sys
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # a full disk: the write fails with EFBIG/ENOSPC
from nanopos.cli.main import main
sys.exit(main(["simulate", "single-axis", "hold", "--duration", "1", "--log", "big.h5"]))
"""


def test_simulate_log_on_a_full_disk(tmp_path):
    (tmp_path / "big.h5").write_bytes(b"previous")
    r = subprocess.run([sys.executable, "-c", SCRIPT.replace('"big.h5"]', '"big.h5", "--force"]')],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nanopos: error:") and "big.h5" in lines[0]
    assert (tmp_path / "big.h5").read_bytes() == b"previous"          # the previous file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.h5"]    # no temporary file left
