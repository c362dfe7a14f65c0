"""The labels' font manager keeps OCP's fontconfig noise off the terminal, and nothing else."""

import subprocess
import sys

CHILD = r"""
import os, sys, types
import OCP.Font

real, calls = OCP.Font.Font_FontMgr, []

class FakeManager:  # the real one, whose first making also writes a noise and a real line
    @staticmethod
    def GetInstance_s():
        if not calls:
            os.write(2, b'Fontconfig warning: "/usr/share/fontconfig/conf.avail/05-reset-dirs-'
                        b'sample.conf", line 6: unknown element "reset-dirs"\n')
            os.write(2, b'Fontconfig error: Cannot load default config file\n')
        calls.append(1)
        return real.GetInstance_s()

    def __getattr__(self, name):
        return getattr(real, name)

if sys.argv[1] == "fake":
    OCP.Font.Font_FontMgr = FakeManager
from linkcad.kit import solids
import build123d
text = build123d.Text("B12", font_size=5, font_path=solids.font_path())
print(round(sum(f.area for f in text.faces()), 6))
"""


def _child(mode):
    return subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True,
                          timeout=300, check=True)


def test_fontconfig_noise_is_dropped_and_other_output_passed_on():
    fake = _child("fake")
    assert "unknown element" not in fake.stderr
    assert "Fontconfig error: Cannot load default config file" in fake.stderr
    real = _child("real")  # the real manager: no noise whatever the system's fontconfig
    assert "Fontconfig warning" not in real.stderr
    assert float(real.stdout) > 0 and real.stdout == fake.stdout  # the same label
