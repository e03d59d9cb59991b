"""The built wheel and sdist (argv 1 and 2) each hold the package's typing marker, its stub and the demonstration
files (python/tag_rs/data/ holds links to data/demos/, resolved when they are built)."""
import sys
import tarfile
import zipfile

NEED = ["tag_rs/py.typed", "tag_rs/_tag_rs.pyi", "tag_rs/data/sparse-reach-L10.jsonl",
        "tag_rs/data/delayed-hopper-v5.jsonl"]
wheel, sdist = zipfile.ZipFile(sys.argv[1]).namelist(), tarfile.open(sys.argv[2]).getnames()
missing = [f"wheel: {f}" for f in NEED if f not in wheel]
missing += [f"sdist: {f}" for f in NEED if not any(n.endswith("/" + f) for n in sdist)]
empty = [m.name for m in tarfile.open(sys.argv[2]).getmembers() if m.name.endswith(".jsonl") and m.size == 0]
if missing or empty:
    sys.exit(f"the built package lacks {missing}; empty files: {empty}")
print(f"wheel and sdist hold {', '.join(NEED)}")
