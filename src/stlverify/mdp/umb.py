"""Storm's binary model archive (UMB) read into arrays: the bulk way a built model leaves Storm.

Storm's explicit models cannot be read from Python in bulk (stormpy's matrix offers a row at a
time), but Storm writes them as a *unified Markov binary* archive (``stormpy.export_to_umb``):
a tar file of little-endian arrays and an ``index.json`` that describes them. Written
uncompressed, the archive costs Storm a few milliseconds for 10⁵ states, and numpy reads each
array with one copy. :func:`read_umb` returns what :mod:`stlverify.mdp.prism` needs:

- ``state_to_choices`` (S + 1), ``choice_to_branches`` (C + 1): offsets, CSR-style;
- ``branch_to_target``, ``branch_to_probability`` (B): the transitions;
- ``choice_action`` (C) indexing ``action_names`` (``""`` for a choice without a label);
- ``initial`` (S, bool), the labels (``aps``, name -> (S,) bool) and the state variables
  (name -> (S,) int64 or float64), decoded from their bit-packed records.

Arrays the archive leaves out take their defaults: a DTMC has no ``state-to-choices`` (one
choice per state), a model without choice labels no actions. Anything the reader does not know
(a probability type other than double, valuation classes that differ between states, a variable
type other than bool, int, uint or double) is refused as a :class:`ModelError` rather than
guessed at.

Examples
--------
>>> import pathlib, tempfile
>>> import stormpy
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> _ = (folder / "coin.prism").write_text('''
... mdp
... module coin
...   x : [-1..2] init 0;
...   [flip] x=0 -> 0.5 : (x'=1) + 0.5 : (x'=-1);
...   [] x!=0 -> true;
... endmodule
... label "heads" = x=1;
... ''')
>>> program = stormpy.parse_prism_program(str(folder / "coin.prism"))
>>> options = stormpy.BuilderOptions()
>>> options = options.set_build_state_valuations().set_build_choice_labels().set_build_all_labels()
>>> write_umb(stormpy.build_model(program, options=options), folder / "coin.umb")
>>> model = read_umb(folder / "coin.umb")
>>> model.n_states, model.n_choices, model.action_names
(3, 3, ('', 'flip'))
>>> model.variables["x"].tolist(), model.aps["heads"].tolist()
([0, 1, -1], [False, True, False])
"""

from __future__ import annotations

import io
import json
import mmap
import os
from dataclasses import dataclass, field
from pathlib import Path

from stlverify.errors import ModelError
from stlverify.lazy import lazy_module

# NumPy on first use: a build child writes an archive without importing it
np = lazy_module("numpy")

__all__ = ["UmbModel", "read_umb", "write_umb"]


@dataclass(frozen=True)
class UmbModel:
    """The arrays of one UMB archive (see the module docstring); sizes S, C, B."""

    n_states: int
    n_choices: int
    state_to_choices: np.ndarray
    choice_to_branches: np.ndarray
    branch_to_target: np.ndarray
    branch_to_probability: np.ndarray
    choice_action: np.ndarray | None
    action_names: tuple[str, ...]
    initial: np.ndarray
    aps: dict[str, np.ndarray] = field(default_factory=dict)
    variables: dict[str, np.ndarray] = field(default_factory=dict)
    variable_names: tuple[str, ...] = ()
    ap_names: tuple[str, ...] = ()
    players: int = 1


def write_umb(model, path: str | os.PathLike[str]) -> None:
    """Storm's `model` as an uncompressed UMB archive at `path` (choice labels as actions)."""
    import stormpy.io

    options = stormpy.io.UmbExportOptions()
    options.compression = stormpy.io.CompressionMode.NO_COMPRESSION
    options.allow_choice_labeling_as_actions = True
    stormpy.io.export_to_umb(model, os.fspath(path), options=options)


def read_umb(
    path: str | os.PathLike[str],
    aps: frozenset[str] | set[str] | None = None,
    variables: frozenset[str] | set[str] | None = None,
) -> UmbModel:
    """Read the UMB archive at `path` (as :func:`write_umb` writes it) into arrays.

    Parameters
    ----------
    path : str or path-like
    aps, variables : set of str, optional
        Only these labels and state variables are decoded (the names of all of them are
        returned anyway, in ``ap_names`` and ``variable_names``); None decodes every one.

    Returns
    -------
    UmbModel
        Its arrays are read-only views of the archive's bytes.

    Raises
    ------
    ModelError
        For an archive this reader does not understand.
    """
    import tarfile  # here: the builder's process writes archives, and never needs it

    path = Path(path)
    with open(path, "rb") as handle:
        # the archive mapped, not read: the arrays are views of its pages, and the members a
        # caller does not ask for (valuations, labels) are never touched
        try:
            whole = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # an empty file, or one that cannot be mapped
            whole = handle.read()
    try:
        with tarfile.open(fileobj=_Reader(whole), mode="r:") as archive:
            members = {member.name: member for member in archive.getmembers()
                       if member.isfile()}
    except tarfile.TarError as error:
        raise ModelError(f"{path}: not a UMB archive ({error})") from None
    if "index.json" not in members:
        raise ModelError(f"{path}: not a UMB archive (no index.json)")
    info = members["index.json"]
    index = json.loads(whole[info.offset_data:info.offset_data + info.size])

    def array(name: str, dtype, default=None) -> np.ndarray | None:
        member = members.get(name)
        if member is None:
            return default
        count = member.size // np.dtype(dtype).itemsize
        return np.frombuffer(whole, dtype, count, member.offset_data)

    return _decode(path, index, array, aps, variables)


class _Reader(io.RawIOBase):
    """A read-only file over a buffer (a mapped archive), without copying it."""

    def __init__(self, buffer) -> None:
        self._view, self._at = memoryview(buffer), 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._at

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._at, io.SEEK_END: len(self._view)}[whence]
        self._at = max(0, base + offset)
        return self._at

    def readinto(self, target) -> int:
        chunk = self._view[self._at:self._at + len(target)]
        target[:len(chunk)] = chunk
        self._at += len(chunk)
        return len(chunk)


def _decode(path, index, array, wanted_aps, wanted_variables) -> UmbModel:
    system = index.get("transition-system", {})
    S, C, B = int(system["#states"]), int(system["#choices"]), int(system["#branches"])
    kind = system.get("branch-probability-type", {"type": "double", "size": 64})
    if kind.get("type") != "double" or int(kind.get("size", 64)) != 64:
        raise ModelError(f"{path}: UMB probabilities of type {kind}, expected 64-bit doubles")
    state_to_choices = array("state-to-choices.bin", "<u8")
    if state_to_choices is None:  # one choice per state (a DTMC)
        if C != S:
            raise ModelError(f"{path}: UMB archive without state-to-choices has {C} choices "
                             f"for {S} states")
        state_to_choices = np.arange(S + 1, dtype=np.uint64)
    choice_to_branches = array("choice-to-branches.bin", "<u8")
    target = array("branch-to-target.bin", "<u8")
    probability = array("branch-to-probability.bin", "<f8")
    if choice_to_branches is None or target is None or probability is None:
        raise ModelError(f"{path}: UMB archive without its transitions")
    if (state_to_choices.size != S + 1 or choice_to_branches.size != C + 1
            or target.size != B or probability.size != B):
        raise ModelError(f"{path}: UMB arrays do not match the sizes of index.json")
    choice_action = array("actions/choices/values.bin", "<u4")
    names: tuple[str, ...] = ()
    if choice_action is not None:
        offsets = array("actions/choices/string-mapping.bin", "<u8")
        strings = array("actions/choices/strings.bin", np.uint8, np.zeros(0, np.uint8))
        text = strings.tobytes()
        names = tuple(text[int(a):int(b)].decode("utf-8")
                      for a, b in zip(offsets[:-1], offsets[1:]))
        if choice_action.size != C or (C and int(choice_action.max()) >= len(names)):
            raise ModelError(f"{path}: UMB choice actions do not match the choices")
    initial = _bits(array("state-is-initial.bin", "<u8"), S)

    aps: dict[str, np.ndarray] = {}
    ap_names = []
    for key, ap in index.get("annotations", {}).get("aps", {}).items():
        if "states" not in ap.get("applies-to", ()):
            continue
        name = ap.get("alias", key)
        ap_names.append(name)
        if wanted_aps is None or name in wanted_aps:
            aps[name] = _bits(array(f"annotations/aps/{key}/states/values.bin", "<u8"), S)

    values: dict[str, np.ndarray] = {}
    variable_names: list[str] = []
    classes = index.get("valuations", {}).get("states", {}).get("classes", [])
    if len(classes) > 1:
        raise ModelError(f"{path}: UMB valuations with {len(classes)} classes of states; "
                         "expected one")
    if classes:
        layout = classes[0]["variables"]
        width = sum(int(entry["type"]["size"]) if "type" in entry else int(entry["padding"])
                    for entry in layout)
        if width % 8:
            raise ModelError(f"{path}: UMB valuation records of {width} bits, expected bytes")
        records = array("valuations/states/valuations.bin", np.uint8)
        if records is None or records.size != S * (width // 8):
            raise ModelError(f"{path}: UMB valuations do not match the states")
        records = records.reshape(S, width // 8)
        position = 0
        for entry in layout:
            if "type" not in entry:
                position += int(entry["padding"])
                continue
            name, size, kind = entry["name"], int(entry["type"]["size"]), entry["type"]["type"]
            variable_names.append(name)
            if wanted_variables is None or name in wanted_variables:
                values[name] = _field(path, records, position, size, kind,
                                      int(entry.get("offset", 0)), name)
            position += size
    return UmbModel(
        n_states=S, n_choices=C, state_to_choices=state_to_choices,
        choice_to_branches=choice_to_branches, branch_to_target=target,
        branch_to_probability=probability, choice_action=choice_action, action_names=names,
        initial=initial, aps=aps, variables=values, variable_names=tuple(variable_names),
        ap_names=tuple(ap_names), players=int(system.get("#players", 1)),
    )


def _bits(words: np.ndarray | None, n: int) -> np.ndarray:
    """The first `n` bits of little-endian 64-bit words, least significant first."""
    if words is None:
        return np.zeros(n, bool)
    return np.unpackbits(words.view(np.uint8), count=n, bitorder="little").astype(bool)


def _field(path, records: np.ndarray, position: int, size: int, kind: str, offset: int,
           name: str) -> np.ndarray:
    """One variable's values out of (S, bytes) records: `size` bits from bit `position`."""
    if kind not in ("bool", "uint", "int", "double") or not 1 <= size <= 64:
        raise ModelError(f"{path}: UMB variable {name!r} of type {kind} ({size} bits) "
                         "is not supported")
    first, shift = position // 8, position % 8
    span = (shift + size + 7) // 8
    window = np.zeros((records.shape[0], 9), np.uint8)
    window[:, :span] = records[:, first:first + span]
    low = window[:, :8].copy().view("<u8").ravel() >> np.uint64(shift)
    if shift and span == 9:
        low |= window[:, 8].astype(np.uint64) << np.uint64(64 - shift)
    if size < 64:
        low &= np.uint64((1 << size) - 1)
    if kind == "double":
        if size != 64:
            raise ModelError(f"{path}: UMB double {name!r} of {size} bits")
        return low.view(np.float64)
    if kind == "bool":
        return low.astype(np.int64)
    value = low.view(np.int64)
    if kind == "int" and size < 64:  # two's complement of `size` bits
        sign = np.int64(1 << (size - 1))
        value = (value ^ sign) - sign
    return value + np.int64(offset)
