#!/usr/bin/env python3
"""Provision MuJoCo 3.17.0 and Gymnasium 1.4.0's MuJoCo model files for serl-bench.

Why this exists: mujoco-rs 7.0.0 binds MuJoCo 3.17.0 exactly and its build script needs the shared
library before any code of ours compiles. The library ships inside the PyPI wheel `mujoco==3.17.0`;
the reference MJCF files (hopper.xml, ...) ship inside the wheel `gymnasium==1.4.0`. This script
downloads both wheels with pip (no other network access), checks their SHA-256, and unpacks:

    $SERL_MUJOCO_HOME/lib/libmujoco.so.3.17.0 (+ libmujoco.so symlink)
    $SERL_MUJOCO_HOME/include/mujoco/*.h
    $SERL_MUJOCO_HOME/assets/{hopper,half_cheetah,walker2d_v5,ant}.xml
    $SERL_MUJOCO_HOME/mujoco.pc

It is idempotent (a stamp file records what was unpacked) and caches the wheels under
$XDG_CACHE_HOME/serl-bench/wheels (default ~/.cache/serl-bench/wheels).

Two ways in:
  * as a pkg-config stand-in: `.cargo/config.toml` sets PKG_CONFIG to `tools/pkg-config`, which calls
    this file; a query for `mujoco` provisions and answers, any other package is handed to the
    system's pkg-config. So a plain `cargo build`/`cargo test` on a fresh clone provisions itself.
  * by hand: `python3 tools/provision_mujoco.py` prints the folder it filled.

A user who has MuJoCo 3.17.0 already sets MUJOCO_DYNAMIC_LINK_DIR (mujoco-rs then skips pkg-config)
and SERL_MUJOCO_ASSETS to a folder holding the four model files.
"""
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

MUJOCO_VERSION = "3.17.0"
GYMNASIUM_VERSION = "1.4.0"
MODELS = ["hopper.xml", "half_cheetah.xml", "walker2d_v5.xml", "ant.xml"]
# SHA-256 of the wheels pip selects with the platform/python tags below.
WHEEL_SHA256 = {
    "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl":
        "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874",
    "gymnasium-1.4.0-py3-none-any.whl":
        "1cb947c59e7c72d8eabb2c2274c00cd20948e69f8452a9ef4092223be24fdf0e",
}
STAMP = f"mujoco-{MUJOCO_VERSION}+gymnasium-{GYMNASIUM_VERSION}"


class ProvisionError(Exception):
    pass


def repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


def home() -> Path:
    env = os.environ.get("SERL_MUJOCO_HOME")
    return Path(env) if env else repo_root() / "target" / f"mujoco-{MUJOCO_VERSION}"


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "serl-bench" / "wheels"


def log(msg: str) -> None:
    print(f"serl-bench provision: {msg}", file=sys.stderr)


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def download(requirement: str, extra: list) -> Path:
    """pip-download one pinned wheel into the cache (pip skips it when already there)."""
    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    name = requirement.split("==")[0]
    have = sorted(cache.glob(f"{name}-{requirement.split('==')[1]}-*.whl"))
    if not have:
        python = os.environ.get("SERL_PYTHON") or shutil.which("python3") or sys.executable
        cmd = [python, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
               "--disable-pip-version-check", "-q", "-d", str(cache), *extra, requirement]
        log(f"downloading {requirement} from PyPI with pip ...")
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except FileNotFoundError as e:
            raise ProvisionError(f"cannot run pip ({e}); install python3 and pip, or set "
                                 "MUJOCO_DYNAMIC_LINK_DIR to an existing MuJoCo 3.17.0 lib/ folder")
        except subprocess.TimeoutExpired:
            raise ProvisionError("pip download timed out after 600 s: is PyPI reachable?")
        if out.returncode != 0:
            raise ProvisionError(
                f"`{' '.join(cmd)}` failed (exit {out.returncode}):\n{out.stderr.strip()}\n"
                "Is PyPI reachable (proxy, PIP_INDEX_URL)? Alternatively set MUJOCO_DYNAMIC_LINK_DIR to "
                "the lib/ folder of an existing MuJoCo 3.17.0 and SERL_MUJOCO_ASSETS to Gymnasium's "
                "mujoco/assets folder.")
        have = sorted(cache.glob(f"{name}-{requirement.split('==')[1]}-*.whl"))
        if not have:
            raise ProvisionError(f"pip reported success but no {requirement} wheel is in {cache}")
    wheel = have[0]
    expected = WHEEL_SHA256.get(wheel.name)
    if expected is not None:
        got = sha256(wheel)
        if got != expected:
            wheel.unlink()
            raise ProvisionError(f"{wheel.name}: SHA-256 {got} differs from the pinned {expected}; "
                                 "the corrupt file was removed, run the build again")
    else:
        log(f"note: no pinned hash for {wheel.name} (platform {platform.machine()}); using it unchecked")
    return wheel


def provision() -> Path:
    dest = home()
    stamp = dest / ".stamp"
    if stamp.is_file() and stamp.read_text().strip() == STAMP and \
            (dest / "lib" / "libmujoco.so").exists() and all((dest / "assets" / m).is_file() for m in MODELS):
        return dest
    arch = platform.machine()
    plat = {"x86_64": "manylinux_2_28_x86_64", "aarch64": "manylinux_2_28_aarch64"}.get(arch)
    if plat is None or sys.platform != "linux":
        raise ProvisionError(f"automatic provisioning supports Linux x86_64/aarch64, not {sys.platform}/{arch}; "
                             "set MUJOCO_DYNAMIC_LINK_DIR to a MuJoCo 3.17.0 lib/ folder")
    mj_wheel = download(f"mujoco=={MUJOCO_VERSION}", ["--platform", plat, "--python-version", "3.11"])
    gym_wheel = download(f"gymnasium=={GYMNASIUM_VERSION}", [])
    tmp = Path(tempfile.mkdtemp(prefix=".provision-", dir=dest.parent if dest.parent.exists() else None))
    try:
        (tmp / "lib").mkdir()
        (tmp / "include" / "mujoco").mkdir(parents=True)
        (tmp / "assets").mkdir()
        lib_name = f"libmujoco.so.{MUJOCO_VERSION}"
        with zipfile.ZipFile(mj_wheel) as z:
            names = z.namelist()
            if f"mujoco/{lib_name}" not in names:
                raise ProvisionError(f"{mj_wheel.name} holds no mujoco/{lib_name}")
            (tmp / "lib" / lib_name).write_bytes(z.read(f"mujoco/{lib_name}"))
            for n in names:
                if n.startswith("mujoco/include/mujoco/") and n.endswith(".h"):
                    (tmp / "include" / "mujoco" / Path(n).name).write_bytes(z.read(n))
        os.symlink(lib_name, tmp / "lib" / "libmujoco.so")
        with zipfile.ZipFile(gym_wheel) as z:
            for m in MODELS:
                (tmp / "assets" / m).write_bytes(z.read(f"gymnasium/envs/mujoco/assets/{m}"))
        (tmp / "mujoco.pc").write_text(
            f"prefix={dest}\nlibdir=${{prefix}}/lib\nincludedir=${{prefix}}/include\n\n"
            f"Name: mujoco\nDescription: MuJoCo physics (from the PyPI wheel mujoco=={MUJOCO_VERSION})\n"
            f"Version: {MUJOCO_VERSION}\nLibs: -L${{libdir}} -lmujoco\nCflags: -I${{includedir}}\n")
        (tmp / ".stamp").write_text(STAMP + "\n")
        if dest.exists():
            shutil.rmtree(dest)
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    log(f"MuJoCo {MUJOCO_VERSION} and Gymnasium {GYMNASIUM_VERSION} models ready in {dest}")
    return dest


def pkg_config(args: list) -> int:
    """Answer the queries the `pkg-config` crate makes for mujoco; hand anything else on."""
    packages = [a for a in args if not a.startswith("-")]
    if not any(p.split()[0] == "mujoco" for p in packages if p):
        for real in ("pkg-config", "pkgconf"):
            exe = shutil.which(real)
            if exe:
                os.execv(exe, [exe, *args])
        print(f"pkg-config is not installed (asked for {packages}); apt-get install pkg-config", file=sys.stderr)
        return 1
    for p in packages:
        parts = p.split()
        if len(parts) == 3 and parts[1] in ("=", ">=", "<=") and parts[2] != MUJOCO_VERSION:
            print(f"serl-bench provides MuJoCo {MUJOCO_VERSION}, not {p}", file=sys.stderr)
            return 1
    try:
        dest = provision()
    except ProvisionError as e:
        print(f"serl-bench: could not provision MuJoCo {MUJOCO_VERSION}: {e}", file=sys.stderr)
        return 1
    out = []
    if "--modversion" in args:
        out.append(MUJOCO_VERSION)
    if "--libs" in args:
        out.append(f"-L{dest / 'lib'} -lmujoco")
    if "--cflags" in args:
        out.append(f"-I{dest / 'include'}")
    if out:
        print(" ".join(out))
    return 0


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--pkg-config":
        return pkg_config(sys.argv[2:])
    try:
        print(provision())
    except ProvisionError as e:
        print(f"serl-bench: could not provision MuJoCo {MUJOCO_VERSION}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
