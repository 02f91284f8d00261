"""One file per network (msgpack), so the same network can be shipped to other processes and hosts.

Format ``neuromesh-network`` version 1 (specified here): a msgpack map

    {"format": "neuromesh-network", "version": 1, "name": str, "seed": int,
     "groups":      [{"name", "n", "neuron": {"compartments": {name: {param: value}}, "joins": {...}} | None,
                      "new_core": true (only where set)}],
     "connections": [{"name", "src", "dst", "dst_cx", "pre", "post", "w", "delay", "sign_mode",
                      "num_weight_bits", "weight_exp", "learning": {...} | None}],
     "probes":      [{"target", "var", "compartment", "ids", "every"}]}

where integer arrays are {"dtype": "<i4" | "<i2" | "<u1", "shape": [n], "data": raw little-endian bytes}.
Loading rebuilds the network through the public API, so a file gets exactly the validation (and the
error messages naming group, field and value) that code does.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import msgpack
import numpy as np

from .model.dendrite import Neuron
from .network import Learning, Network

FORMAT = "neuromesh-network"
VERSION = 1


class NetFileError(ValueError):
    pass


def _arr(a: np.ndarray) -> dict:
    a = np.asarray(a)
    dt = "<u1" if a.size and a.min() >= 0 and a.max() < 256 else ("<i2" if a.size and abs(a).max() < 2**15 else "<i4")
    return {"dtype": dt, "shape": list(a.shape), "data": a.astype(dt).tobytes()}


def _unarr(d, where: str) -> np.ndarray:
    try:
        dt = np.dtype(d["dtype"])
        if dt.kind not in "iu" or dt.itemsize > 4:
            raise ValueError(f"dtype {d['dtype']!r} is not a supported integer type")
        a = np.frombuffer(d["data"], dtype=dt)
        return a.reshape(d["shape"]).astype(np.int64)
    except (KeyError, TypeError, ValueError) as e:
        raise NetFileError(f"{where}: bad array ({e})") from None


def to_bytes(net: Network) -> bytes:
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "name": net.name,
        "seed": net.seed,
        "groups": [{"name": g.name, "n": g.n, "neuron": None if g.is_input else g.neuron.to_dict()}
                   | ({"new_core": True} if g.new_core else {}) for g in net.groups.values()],
        "connections": [
            {"name": c.name, "src": c.src, "dst": c.dst, "dst_cx": c.dst_cx, "pre": _arr(c.pre), "post": _arr(c.post),
             "w": _arr(c.w), "delay": _arr(c.delay), "sign_mode": c.sign_mode, "num_weight_bits": c.num_weight_bits,
             "weight_exp": c.weight_exp, "learning": None if c.learning is None else c.learning.to_dict()}
            for c in net.connections.values()
        ],
        "probes": [{"target": p.target, "var": p.var, "compartment": p.compartment,
                    "ids": None if p.ids is None else list(p.ids), "every": p.every} for p in net.probes],
    }  # fmt: skip
    return msgpack.packb(doc, use_bin_type=True)


def from_bytes(data: bytes, where: str = "network file") -> Network:
    try:
        doc = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as e:
        raise NetFileError(f"{where}: not a readable msgpack document ({type(e).__name__}: {e})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise NetFileError(f"{where}: not a {FORMAT} file")
    if type(doc.get("version")) is not int or doc["version"] != VERSION:
        raise NetFileError(f"{where}: {FORMAT} version {doc.get('version')!r}; this build reads version {VERSION}")
    try:
        net = Network(name=doc["name"], seed=doc["seed"])
        for g in doc["groups"]:
            if g["neuron"] is None:
                net.input(g["name"], g["n"])
            else:
                net.group(g["name"], g["n"], Neuron.from_dict(g["neuron"]), new_core=g.get("new_core", False))
        for c in doc["connections"]:
            cw = f"{where}, connection {c['name']!r}"
            net.connect(
                c["src"],
                c["dst"] if c["dst_cx"] is None else (c["dst"], c["dst_cx"]),
                w=_unarr(c["w"], cw), delay=_unarr(c["delay"], cw), kind="edges",
                pre=_unarr(c["pre"], cw), post=_unarr(c["post"], cw), sign_mode=c["sign_mode"],
                num_weight_bits=c["num_weight_bits"], weight_exp=c["weight_exp"],
                learning=None if c["learning"] is None else Learning.from_dict(c["learning"]), name=c["name"],
            )  # fmt: skip
        for p in doc["probes"]:
            net.probe(p["target"], p["var"], compartment=p["compartment"], ids=p["ids"], every=p["every"])
    except NetFileError:
        raise
    except (KeyError, TypeError, AttributeError, IndexError) as e:  # a field of the wrong shape
        raise NetFileError(f"{where}: missing or mistyped field ({type(e).__name__}: {e})") from None
    except ValueError as e:
        raise NetFileError(f"{where}: {e}") from None
    return net


def save(net: Network, path: str | Path) -> str:
    """Write the file; returns its sha256 (the network hash recorded in run manifests)."""
    data = to_bytes(net)
    Path(path).write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def load(path: str | Path) -> Network:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise NetFileError(f"{p}: cannot read ({e.strerror})") from None
    return from_bytes(data, str(p))


def network_hash(net: Network) -> str:
    return hashlib.sha256(to_bytes(net)).hexdigest()
