"""The values dcm_client returns: plain dataclasses and numpy arrays.

Each mirrors a message of proto/dcm/v1/dcm.proto (named in its docstring);
enums become their names without the prefix ("SERVING", "meters").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple, Union

import numpy as np


@dataclass(frozen=True)
class Tls:
    """TLS settings of a Client (server authentication, optionally mTLS).

    Each PEM value is a file path or the PEM bytes themselves.

    Attributes:
      root_ca: CA certificate that signed the server's; None = the system roots.
      cert, key: client certificate chain and private key for mTLS (both or none).
      server_name: name the server certificate must carry when it differs from
        the target's host (e.g. "localhost" when dialling 127.0.0.1).
    """

    root_ca: Optional[Union[str, bytes]] = None
    cert: Optional[Union[str, bytes]] = None
    key: Optional[Union[str, bytes]] = None
    server_name: Optional[str] = None


@dataclass(frozen=True, eq=False)
class Prediction:
    """A PredictResponse.

    Attributes:
      trajectories: float64 array (agents, samples, pred_len, 2) of (x, y) in
        `units`, agents in the order of the request (agent_ids); the first
        point is one step after the last observed one.
      agent_ids: the agents' ids, in the order of `trajectories`.
      scene, units ("pixels" or "meters"), predictor ("deep-context-maps" or
        the fallback's name), fallback (the scene was unknown and the server
        answered with its map-free fallback), request_id, obs_len, pred_len.
      weights_version, map_version: the consistent pair that produced every
        sample (0 for a fallback answer).
    """

    trajectories: np.ndarray
    agent_ids: Tuple[str, ...]
    scene: str
    units: str
    weights_version: int
    map_version: int
    predictor: str
    fallback: bool
    request_id: str
    obs_len: int
    pred_len: int

    def __getitem__(self, agent_id: str) -> np.ndarray:
        """Returns the (samples, pred_len, 2) samples of one agent; KeyError if absent."""
        try:
            return self.trajectories[self.agent_ids.index(agent_id)]
        except ValueError:
            raise KeyError(agent_id) from None


@dataclass(frozen=True)
class StreamPrediction:
    """A StreamPrediction: the answer to step `step` (0 = the first) of a stream.

    prediction holds the agents that have obs_len consecutive positions so far
    (possibly none: trajectories of shape (0, samples, pred_len, 2)).
    """

    step: int
    prediction: Prediction


@dataclass(frozen=True)
class Version:
    """A VersionStatus: a weights version, or a map version of a scene."""

    version: int
    # For a map version, the weights version it belongs to.
    weights_version: int
    loaded: bool
    serving: bool
    # Why the server refused it, when it did.
    error: str


@dataclass(frozen=True)
class Scene:
    """A SceneStatus.

    state is "LOADING", "SERVING" or "FAILED"; pinned_map_version 0 = follows
    the newest version; scale is the network's normalisation in pixels per
    unit (not pixels per metre).
    """

    name: str
    state: str
    weights_version: int
    map_version: int
    pinned_map_version: int
    map_versions: Tuple[Version, ...]
    height: int
    width: int
    scale: float
    has_homography: bool


@dataclass(frozen=True)
class Versions:
    """A ListVersionsResponse: weights versions, and the scene's map versions."""

    weights: Tuple[Version, ...]
    maps: Tuple[Version, ...]


@dataclass(frozen=True)
class ServerStatus:
    """A GetStatusResponse."""

    server_version: str
    store_root: str
    # False while the server starts or drains.
    serving: bool
    scenes: Tuple[Scene, ...]
    weights_versions: Tuple[Version, ...]
    obs_len: int
    pred_len: int
    reloads_ok: int
    reloads_failed: int
    last_reload_error: str
    # Requests by gRPC code name ("OK", "INVALID_ARGUMENT", ...).
    requests_by_code: Dict[str, int] = field(default_factory=dict)
    resident_bytes: int = 0
    uptime_seconds: float = 0.0


@dataclass(frozen=True)
class UploadResult:
    """An UploadSceneResponse: the new map version, servable at once."""

    scene: str
    map_version: int
    weights_version: int
    height: int
    width: int


@dataclass(frozen=True)
class ReloadResult:
    """A ReloadResponse: versions loaded and refused, as "weights/3", "maps/eth/4"."""

    loaded: Tuple[str, ...]
    failed: Tuple[str, ...]
