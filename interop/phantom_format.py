"""Phantom's standard binary dump format: a reader and a writer (numpy only).

The layout, as Phantom writes it (``src/main/utils_dumpfiles.f90`` and
``write_fulldump`` in ``src/main/readwrite_dumps.f90``), is a Fortran
unformatted sequential file: every record is framed by a 4-byte length before
and after its payload (gfortran's ``-frecord-marker=4``).  The records are

1. ``int1, r1, int2, iversion, int1o``: the magic numbers 060769 (int*4),
   real(060878) as the default real (8 bytes in a double-precision build, 4
   otherwise: this record's length tells which), 060878, the format version (1)
   and 690706; byte order follows from which order reads 060769;
2. the file identifier, 100 characters: ``F`` (full dump) or ``S`` (small),
   ``T`` (tagged), then ``:Phantom:<version>:<git sha> (...)``;
3. the header, for each of the eight data types (default integer, int*1,
   int*2, int*4, int*8, default real, real*4, real*8) a record with the count
   ``n`` and, when ``n > 0``, a record of ``n`` 16-character tags and one of
   ``n`` values (a tag repeated k times holds an array of k values, e.g.
   ``massoftype``);
4. the number of array blocks (``nblocks x narraylengths``);
5. per MPI block: ``narraylengths`` block headers (int*8 length, then eight
   int*4 counts of arrays per data type), then the arrays of each block, type
   by type, each as a 16-character tag record and a data record.

Array block 1 holds the particles (``x y z`` default real, ``h`` real*4,
``vx vy vz`` [``u``], ``iorig`` ...), block 2 the sink particles.  Values are in
the code units of the header (``udist``, ``umass``, ``utime``, real*8, cgs),
in which G = 1.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PeerFileError, expected

#: Magic numbers of record 1.
INT1, INT2, INT1O = 60769, 60878, 690706
#: The eight data types in file order.
TYPES = ("int", "int1", "int2", "int4", "int8", "real", "real4", "real8")
TAG_LEN = 16
FILEID_LEN = 100


def _dtypes(real_bytes: int, endian: str) -> dict[str, np.dtype]:
    """numpy dtypes of the eight data types (default integer: 4 bytes)."""
    codes = {"int": "i4", "int1": "i1", "int2": "i2", "int4": "i4", "int8": "i8",
             "real": f"f{real_bytes}", "real4": "f4", "real8": "f8"}
    return {k: np.dtype(endian + c) for k, c in codes.items()}


class _Records:
    """Cursor over the Fortran records of a byte buffer."""

    def __init__(self, path: Path, data: bytes, endian: str):
        self.path, self.data, self.endian, self.pos = path, data, endian, 0

    def next(self, what: str) -> memoryview:
        d, p = self.data, self.pos
        if p + 4 > len(d):
            raise expected(self.path, f"a Phantom dump record ({what}) at byte {p}",
                           "the end of the file (truncated?)")
        (n,) = struct.unpack(self.endian + "i", d[p:p + 4])
        if n < 0:
            raise expected(self.path, f"a Phantom dump record ({what}) at byte {p}",
                           f"a record marker {n} (records over 2 GiB are not supported)")
        if p + 8 + n > len(d):
            raise expected(self.path, f"a {n}-byte record ({what}) at byte {p}",
                           f"only {len(d) - p - 4} bytes left (truncated file)")
        (m,) = struct.unpack(self.endian + "i", d[p + 4 + n:p + 8 + n])
        if m != n:
            raise expected(self.path, f"a closing record marker {n} ({what}) at byte "
                           f"{p + 4 + n}", f"{m} (corrupt file)")
        self.pos = p + 8 + n
        return memoryview(d)[p + 4:p + 4 + n]

    def array(self, dtype: np.dtype, count: int, what: str) -> np.ndarray:
        rec = self.next(what)
        if len(rec) != count * dtype.itemsize:
            raise expected(self.path, f"{count} values of {dtype.itemsize} bytes ({what})",
                           f"a {len(rec)}-byte record")
        return np.frombuffer(rec, dtype=dtype).copy()

    def tags(self, count: int, what: str) -> list[str]:
        rec = bytes(self.next(what))
        if len(rec) != count * TAG_LEN:
            raise expected(self.path, f"{count} tags of {TAG_LEN} characters ({what})",
                           f"a {len(rec)}-byte record")
        return [rec[i:i + TAG_LEN].decode("ascii", "replace").strip()
                for i in range(0, len(rec), TAG_LEN)]


@dataclass
class PhantomDump:
    """A Phantom dump as read: identifier, header and array blocks.

    Attributes
    ----------
    fileid : str
        The 100-character identifier (full/small, tagged, version, git sha, date).
    header : dict
        Tag -> value; a tag that appears k > 1 times holds a list of k values.
    header_types : dict
        Tag -> the data type it was stored as (one of :data:`TYPES`).
    blocks : list of dict
        Per array block (1: particles, 2: sinks, ...): tag -> array, with the
        MPI blocks of the file concatenated.
    real_bytes : int
        Size of the default real (8 in a double-precision build).
    endian : str
        ``"<"`` or ``">"``.
    """

    fileid: str
    header: dict[str, Any]
    header_types: dict[str, str]
    blocks: list[dict[str, np.ndarray]] = field(default_factory=list)
    real_bytes: int = 8
    endian: str = "<"

    @property
    def full(self) -> bool:
        """True for a full dump (velocities and all arrays), False for a small one."""
        return self.fileid[:1] == "F"

    @property
    def particles(self) -> dict[str, np.ndarray]:
        """The arrays of block 1 (gas and other SPH particles)."""
        return self.blocks[0] if self.blocks else {}

    @property
    def version(self) -> str:
        """``<version>:<git sha>`` from the identifier ('' when absent)."""
        parts = self.fileid.split(" ")[0].split(":")
        return ":".join(p for p in parts[2:4] if p)


def _endian_and_real(path: Path, data: bytes) -> tuple[str, int]:
    """Byte order and default-real size from record 1."""
    for endian in "<>":
        if len(data) < 8:
            break
        (n,) = struct.unpack(endian + "i", data[:4])
        if n in (20, 24):
            (i1,) = struct.unpack(endian + "i", data[4:8])
            if i1 == INT1:
                return endian, n - 16
    raise expected(path, "a Phantom binary dump (first record: magic number 060769 and a "
                   "real)", f"{data[:8].hex() or 'an empty file'} at its start")


def read_dump(path: str | Path) -> PhantomDump:
    """Read a Phantom full or small binary dump.

    Raises
    ------
    PeerFileError
        The file is not a Phantom dump, is truncated or inconsistent (the
        message names the file and what was expected).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PeerFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    endian, real_bytes = _endian_and_real(path, data)
    dt = _dtypes(real_bytes, endian)
    rec = _Records(path, data, endian)
    first = rec.next("magic numbers")
    fmt = endian + ("i" + ("d" if real_bytes == 8 else "f") + "iii")
    i1, r1, i2, version, i1o = struct.unpack(fmt, first)
    if (i1, int(round(r1)), i2, i1o) != (INT1, INT2, INT2, INT1O):
        raise expected(path, "Phantom magic numbers 060769 060878 060878 690706",
                       f"{i1} {r1} {i2} {i1o}")
    if version != 1:
        raise expected(path, "Phantom dump format version 1", f"version {version}")
    fileid = bytes(rec.next("file identifier")).decode("ascii", "replace").rstrip()
    if fileid[1:2] != "T":
        raise expected(path, "a tagged Phantom dump (identifier 'xT:...')", repr(fileid[:20]))
    header: dict[str, Any] = {}
    header_types: dict[str, str] = {}
    for t in TYPES:
        (n,) = rec.array(dt["int"], 1, f"header count of {t}")
        if n < 0 or n > 10**6:
            raise expected(path, f"a header count of {t} values", str(n))
        if n == 0:
            continue
        tags = rec.tags(n, f"header tags of {t}")
        vals = rec.array(dt[t], n, f"header values of {t}")
        for tag, v in zip(tags, vals):
            v = v.item()
            if tag in header and header_types.get(tag) == t:
                prev = header[tag]
                header[tag] = (prev if isinstance(prev, list) else [prev]) + [v]
            elif tag not in header:
                header[tag] = v
                header_types[tag] = t
    (nblockarrays,) = rec.array(dt["int"], 1, "number of array blocks")
    nblocks = int(_first(header.get("nblocks", 1)))
    if nblocks < 1 or nblockarrays < nblocks or nblockarrays % nblocks:
        raise expected(path, f"a number of array blocks divisible by nblocks = {nblocks}",
                       str(nblockarrays))
    narr = nblockarrays // nblocks
    blocks: list[dict[str, list[np.ndarray]]] = [{} for _ in range(narr)]
    bh_dtype = np.dtype([("n", endian + "i8"), ("nums", endian + "i4", (8,))])
    for _ in range(nblocks):
        heads = []
        for j in range(narr):
            raw = rec.next(f"header of array block {j + 1}")
            if len(raw) != bh_dtype.itemsize:
                raise expected(path, f"a {bh_dtype.itemsize}-byte array block header",
                               f"{len(raw)} bytes")
            h = np.frombuffer(raw, dtype=bh_dtype)[0]
            heads.append((int(h["n"]), [int(x) for x in h["nums"]]))
        for j, (n, nums) in enumerate(heads):
            for t, count in zip(TYPES, nums):
                for _ in range(count):
                    (tag,) = rec.tags(1, f"array tag in block {j + 1}")
                    arr = rec.array(dt[t], n, f"array '{tag}' of block {j + 1}")
                    blocks[j].setdefault(tag, []).append(arr)
    out = [{k: np.concatenate(v) for k, v in b.items()} for b in blocks]
    return PhantomDump(fileid, header, header_types, out, real_bytes, endian)


def _first(v: Any) -> Any:
    return v[0] if isinstance(v, list) else v


def _record(endian: str, payload: bytes) -> bytes:
    n = struct.pack(endian + "i", len(payload))
    return n + payload + n


def _tags(tags: list[str]) -> bytes:
    return b"".join(t.encode("ascii")[:TAG_LEN].ljust(TAG_LEN) for t in tags)


def write_dump(path: str | Path, fileid: str, header: list[tuple[str, str, Any]],
               blocks: list[list[tuple[str, str, np.ndarray]]], endian: str = "<") -> None:
    """Write a tagged Phantom dump (double-precision default real, one MPI block).

    Parameters
    ----------
    path : path
        The file to write.
    fileid : str
        The identifier (at most 100 characters; must start ``FT:Phantom`` for a
        full dump Phantom starts from).
    header : list of (type, tag, value)
        Header entries; a value that is a sequence is written as that many
        entries with the same tag (how Phantom stores arrays in its header).
    blocks : list of list of (type, tag, array)
        Per array block, its arrays (all of one block have the same length).
    """
    dt = _dtypes(8, endian)
    out = [_record(endian, struct.pack(endian + "idiii", INT1, float(INT2), INT2, 1, INT1O)),
           _record(endian, fileid.encode("ascii")[:FILEID_LEN].ljust(FILEID_LEN))]
    for t in TYPES:
        items = [(tag, v) for tt, tag, val in header if tt == t
                 for v in (val if isinstance(val, (list, tuple, np.ndarray)) else [val])]
        out.append(_record(endian, np.array([len(items)], dt["int"]).tobytes()))
        if items:
            out.append(_record(endian, _tags([k for k, _ in items])))
            out.append(_record(endian, np.array([v for _, v in items], dt[t]).tobytes()))
    out.append(_record(endian, np.array([len(blocks)], dt["int"]).tobytes()))
    bh_dtype = np.dtype([("n", endian + "i8"), ("nums", endian + "i4", (8,))])
    for arrays in blocks:
        n = len(arrays[0][2]) if arrays else 0
        if any(len(a) != n for _, _, a in arrays):
            raise ValueError("arrays of one block must have the same length")
        h = np.zeros(1, bh_dtype)
        h["n"] = n
        h["nums"] = [sum(1 for tt, _, _ in arrays if tt == t) for t in TYPES]
        out.append(_record(endian, h.tobytes()))
    for arrays in blocks:
        for t in TYPES:
            for tt, tag, arr in arrays:
                if tt == t:
                    out.append(_record(endian, _tags([tag])))
                    out.append(_record(endian, np.ascontiguousarray(arr, dt[t]).tobytes()))
    Path(path).write_bytes(b"".join(out))
