"""dcm_client.Client: every call of dcm-server (proto/dcm/v1/dcm.proto).

Thread-safe: one Client (one gRPC channel) may be used from many threads.
Every refused call raises DcmError with the gRPC code and the server's
message; bad arguments that cannot be sent at all raise ValueError or
TypeError before any call.
"""
from __future__ import annotations

import json
import os
from typing import (Any, Callable, Iterable, Iterator, List, Mapping, Optional,
                    Sequence, Tuple, Union)

import grpc
import numpy as np

from dcm_client._proto.dcm.v1 import dcm_pb2, dcm_pb2_grpc
from dcm_client._proto.health.v1 import health_pb2
from dcm_client.errors import from_rpc_error
from dcm_client.types import (Prediction, ReloadResult, Scene, ServerStatus,
                              StreamPrediction, Tls, UploadResult, Version,
                              Versions)

PathOrBytes = Union[str, "os.PathLike[str]", bytes]
Tracks = Union[Mapping[Any, Any], np.ndarray, Sequence[Any]]

# Bytes of image / labels per UploadScene chunk (gRPC's default receive limit
# is 4 MiB per message; the C++ client sends the same).
UPLOAD_CHUNK_BYTES = 64 * 1024

# The health methods by path: the generated health messages live in their own
# proto package (setup.py says why), so no generated stub names them.
_HEALTH_CHECK = "/grpc.health.v1.Health/Check"
_HEALTH_WATCH = "/grpc.health.v1.Health/Watch"

_UNITS = {"pixels": dcm_pb2.UNITS_PIXELS, "meters": dcm_pb2.UNITS_METERS}
_UNIT_NAMES = {dcm_pb2.UNITS_UNSPECIFIED: "pixels", dcm_pb2.UNITS_PIXELS: "pixels",
               dcm_pb2.UNITS_METERS: "meters"}
_LOAD_STATES = {dcm_pb2.LOAD_STATE_UNSPECIFIED: "UNSPECIFIED",
                dcm_pb2.LOAD_STATE_LOADING: "LOADING",
                dcm_pb2.LOAD_STATE_SERVING: "SERVING",
                dcm_pb2.LOAD_STATE_FAILED: "FAILED"}


class Client:
    """A connection to one dcm-server.

    Args:
      target: "host:port" of the server's gRPC port.
      token: bearer token of the server's --admin-token; sent on the
        SceneAdminService calls (upload_scene, scenes, versions, pin,
        rollback, reload) only, as predictions need none.
      tls: False = plaintext; True = TLS with the system roots; a Tls for a
        private CA, mTLS or another server name.
      timeout: default deadline of one call in seconds, retries included
        (None = none). stream() and watch_health() default to no deadline.
      retries: extra attempts of a call that failed UNAVAILABLE (capped
        exponential backoff, 0.05 s to 1 s, within the deadline; gRPC's own
        retry policy, at most 4). Other codes are raised at once.
      options: further gRPC channel options, as for grpc.insecure_channel.

    Constructing a Client does not connect; the first call does.
    """

    def __init__(self, target: str = "127.0.0.1:50051", token: Optional[str] = None,
                 tls: Union[bool, Tls] = False, *, timeout: Optional[float] = 10.0,
                 retries: int = 3, options: Sequence[Tuple[str, Any]] = ()) -> None:
        if not isinstance(retries, int) or not 0 <= retries <= 4:
            raise ValueError("retries: expected an int in 0..4, got %r" % (retries,))
        self.target = target
        self.timeout = timeout
        self._admin_metadata = (("authorization", "Bearer " + token),) if token else ()
        channel_options = [("grpc.enable_retries", 1 if retries else 0)]
        if retries:
            channel_options.append(("grpc.service_config", _retry_config(retries)))
        channel_options += list(options)
        if tls is False or tls is None:
            self._channel = grpc.insecure_channel(target, options=channel_options)
        else:
            settings = Tls() if tls is True else tls
            if not isinstance(settings, Tls):
                raise TypeError("tls: expected a bool or dcm_client.Tls, got %r" % (tls,))
            if (settings.cert is None) != (settings.key is None):
                raise ValueError("tls: cert and key go together (mTLS)")
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_pem(settings.root_ca),
                private_key=_pem(settings.key),
                certificate_chain=_pem(settings.cert))
            if settings.server_name:
                channel_options.append(("grpc.ssl_target_name_override", settings.server_name))
            self._channel = grpc.secure_channel(target, credentials, options=channel_options)
        self._prediction = dcm_pb2_grpc.PredictionServiceStub(self._channel)
        self._admin = dcm_pb2_grpc.SceneAdminServiceStub(self._channel)
        self._health_check = self._channel.unary_unary(
            _HEALTH_CHECK, request_serializer=health_pb2.HealthCheckRequest.SerializeToString,
            response_deserializer=health_pb2.HealthCheckResponse.FromString)
        self._health_watch = self._channel.unary_stream(
            _HEALTH_WATCH, request_serializer=health_pb2.HealthCheckRequest.SerializeToString,
            response_deserializer=health_pb2.HealthCheckResponse.FromString)

    def close(self) -> None:
        """Closes the channel; calls in flight are cancelled."""
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- PredictionService -------------------------------------------------

    def predict(self, scene: str, tracks: Tracks, samples: int = 1, units: str = "pixels",
                seed: Optional[int] = None, timeout: Optional[float] = None, *,
                map_version: int = 0, weights_version: int = 0,
                request_id: str = "", walkable_candidates: int = 0) -> Prediction:
        """Predicts the next pred_len positions of every agent, `samples` times.

        The agents of one call are one window: the network pools them together,
        so send the agents that share the scene at the same time together.

        Args:
          scene: the scene's name.
          tracks: {agent_id: (obs_len, 2) array of observed (x, y), oldest first},
            or an array (agents, obs_len, 2) (ids "0", "1", ...). Ids are str()ed.
          samples: samples per agent, 1..the server's --max-samples.
          units: "pixels" (x = column, y = row of the reference image) or
            "meters" (the scene's world frame; needs its homography).
          seed: None = fresh noise; an int in 1..2**64-1 makes the answer
            reproducible for the same request and versions.
          timeout: seconds; None = the client's default.
          map_version, weights_version: pin this call to loaded versions
            (0 = what the server serves for the scene).
          request_id: echoed and logged by the server (it makes one if empty).
          walkable_candidates: 0 = off; otherwise the server draws this many
            samples per agent and returns the `samples` with the fewest points
            where the scene's map decodes as not walkable (sample 0 stays the
            mode); up to its --max-candidates.

        Returns:
          a Prediction: trajectories (agents, samples, pred_len, 2) plus the
          versions that produced them.

        Raises:
          DcmError: INVALID_ARGUMENT naming the field (agents[i].observed for a
            wrong point count, NaN or a point far outside the scene; agents;
            num_samples; walkable_candidates; scene), FAILED_PRECONDITION (units:
            meters without a homography; walkable_candidates for a model
            without a decoded map), NOT_FOUND (unknown scene, pinned version not loaded),
            UNAVAILABLE, RESOURCE_EXHAUSTED, DEADLINE_EXCEEDED.
          ValueError, TypeError: tracks, units or seed that cannot be sent.
        """
        ids, arrays = _tracks(tracks)
        request = dcm_pb2.PredictRequest(
            scene=scene, units=_units(units), num_samples=_int("samples", samples),
            seed=_seed(seed), map_version=_int("map_version", map_version),
            weights_version=_int("weights_version", weights_version), request_id=request_id,
            walkable_candidates=_int("walkable_candidates", walkable_candidates))
        for agent_id, observed in zip(ids, arrays):
            agent = request.agents.add(id=agent_id)
            for x, y in observed.tolist():
                agent.observed.add(x=x, y=y)
        response = self._unary(self._prediction.Predict, request, timeout, "Predict", ids=ids,
                               scene=scene)
        return _prediction(response, request.num_samples or 1)

    def stream(self, scene: str, steps: Iterable[Union[Mapping[Any, Any], np.ndarray]],
               samples: int = 1, units: str = "pixels", seed: Optional[int] = None,
               timeout: Optional[float] = None, *,
               walkable_candidates: int = 0) -> Iterator[StreamPrediction]:
        """Continuous observation over PredictStream: one answer per step.

        Args:
          steps: an iterable (a list, or a generator fed live) of steps, each
            {agent_id: (x, y)} or an array (agents, 2) (ids "0", "1", ...): the
            current position of every agent seen at that time step. The server
            keeps each agent's last obs_len positions; an agent missing from a
            step loses its history.
          samples, units, seed, walkable_candidates: as for predict(), for every
            step.
          timeout: seconds for the whole stream; None = no deadline.

        Yields:
          a StreamPrediction per step, in order, with the agents that have
          obs_len consecutive positions (possibly none).

        Raises:
          DcmError: the status a bad step ends the stream with (as predict()
            would return, e.g. INVALID_ARGUMENT agents[i].position, NOT_FOUND).
          ValueError, TypeError: a step that cannot be sent (raised after the
            answers to the steps before it).
        """
        units_value = _units(units)
        num_samples = _int("samples", samples)
        candidates = _int("walkable_candidates", walkable_candidates)
        seed_value = _seed(seed)
        sent_ids: List[Tuple[str, ...]] = []
        refused: List[BaseException] = []

        def requests() -> Iterator[dcm_pb2.StreamStep]:
            source = iter(steps)
            index = 0
            while True:
                try:
                    step = next(source)
                    ids, positions = _positions(step, index)
                except StopIteration:
                    return
                except Exception as e:  # a bad step, or the caller's generator failing
                    refused.append(e)
                    return  # half-close: the server answers the steps sent
                message = dcm_pb2.StreamStep(scene=scene, units=units_value,
                                             num_samples=num_samples, seed=seed_value,
                                             walkable_candidates=candidates)
                for agent_id, (x, y) in zip(ids, positions.tolist()):
                    message.agents.add(id=agent_id, position=dcm_pb2.Point(x=x, y=y))
                sent_ids.append(ids)
                index += 1
                yield message

        # The scene also goes in the x-dcm-scene header: a router in front of
        # scene shards sees headers, not messages (deploy/README.md).
        metadata = (("x-dcm-scene", scene),) if scene.isascii() and scene.isprintable() else ()
        call = self._prediction.PredictStream(requests(), timeout=timeout,
                                              metadata=metadata or None)
        answered = 0
        try:
            for out in call:
                answered += 1
                yield StreamPrediction(step=out.step,
                                       prediction=_prediction(out.prediction, num_samples or 1))
        except grpc.RpcError as e:
            ids = sent_ids[answered] if answered < len(sent_ids) else None
            raise from_rpc_error(e, "PredictStream", ids) from None
        finally:
            call.cancel()  # no-op once the stream ended; ends it if the caller stopped early
        if refused:
            raise refused[0]

    def status(self, timeout: Optional[float] = None) -> ServerStatus:
        """Returns GetStatus: versions, load state and counters (no token needed)."""
        r = self._unary(self._prediction.GetStatus, dcm_pb2.GetStatusRequest(), timeout,
                        "GetStatus")
        return ServerStatus(
            server_version=r.server_version, store_root=r.store_root, serving=r.serving,
            scenes=tuple(_scene(s) for s in r.scenes),
            weights_versions=tuple(_version(v) for v in r.weights_versions),
            obs_len=r.obs_len, pred_len=r.pred_len, reloads_ok=r.reloads_ok,
            reloads_failed=r.reloads_failed, last_reload_error=r.last_reload_error,
            requests_by_code={c.name: c.value for c in r.requests_by_code},
            resident_bytes=r.resident_bytes, uptime_seconds=r.uptime_seconds)

    # -- SceneAdminService (the token, when given) -------------------------

    def upload_scene(self, scene: str, image: PathOrBytes, *,
                     homography: Optional[Any] = None, scale: float = 0.0,
                     labels: Optional[PathOrBytes] = None,
                     polygons: Optional[Union[PathOrBytes, Mapping[str, Any]]] = None,
                     timeout: Optional[float] = None) -> UploadResult:
        """Adds a scene (or a new map of a known one) from its reference image.

        The server encodes the image with the serving weights' map encoder and
        publishes a new map version; the scene can be predicted on when this
        returns.

        Args:
          scene: name, 1..64 characters of [a-z0-9_-].
          image: PNG or JPEG, a path or the bytes.
          homography: 3x3 world_from_pixel (pixels (column, row, 1) to metres),
            row-major; None = no homography (then only pixels, and scale > 0).
          scale: pixels per normalised unit; 0 = derived from the homography.
          labels: PNG label image (walkable 255, obstacle 0, unknown 128) of the
            image's size, a path or the bytes.
          polygons: label polygons (docs/labels.md): a path, JSON bytes, or the
            parsed JSON object. At most one of labels and polygons.
          timeout: seconds; None = the client's default.

        Raises:
          DcmError: INVALID_ARGUMENT naming the field (header.scene,
            header.world_from_pixel, image, labels, scale, ...) with the store
            unchanged; FAILED_PRECONDITION for a scene this server does not
            serve; UNAUTHENTICATED / PERMISSION_DENIED for a missing or wrong
            token.
          OSError: a file that cannot be read. ValueError: both label kinds.
        """
        if labels is not None and polygons is not None:
            raise ValueError("upload_scene: give labels or polygons, not both")
        image_bytes = _read(image)
        label_format = dcm_pb2.SceneHeader.LABEL_FORMAT_NONE
        label_bytes = b""
        if labels is not None:
            label_format, label_bytes = dcm_pb2.SceneHeader.LABEL_FORMAT_PNG, _read(labels)
        elif polygons is not None:
            label_format = dcm_pb2.SceneHeader.LABEL_FORMAT_POLYGONS_JSON
            label_bytes = (json.dumps(polygons).encode() if isinstance(polygons, (Mapping, list))
                           else _read(polygons))
        header = dcm_pb2.SceneHeader(
            scene=scene, scale=float(scale), image_bytes=len(image_bytes),
            labels_bytes=len(label_bytes), label_format=label_format,
            world_from_pixel=([] if homography is None
                              else np.asarray(homography, dtype=np.float64).ravel().tolist()))

        def chunks() -> Iterator[dcm_pb2.UploadSceneChunk]:
            yield dcm_pb2.UploadSceneChunk(header=header)
            for i in range(0, len(image_bytes), UPLOAD_CHUNK_BYTES):
                yield dcm_pb2.UploadSceneChunk(image=image_bytes[i:i + UPLOAD_CHUNK_BYTES])
            for i in range(0, len(label_bytes), UPLOAD_CHUNK_BYTES):
                yield dcm_pb2.UploadSceneChunk(labels=label_bytes[i:i + UPLOAD_CHUNK_BYTES])

        r = self._unary(self._admin.UploadScene, None, timeout, "UploadScene", admin=True,
                        request_iterator=chunks, scene=scene)
        return UploadResult(scene=r.scene, map_version=r.map_version,
                            weights_version=r.weights_version, height=r.height, width=r.width)

    def scenes(self, timeout: Optional[float] = None) -> List[Scene]:
        """Returns every scene the server knows, with its versions and state."""
        r = self._unary(self._admin.ListScenes, dcm_pb2.ListScenesRequest(), timeout,
                        "ListScenes", admin=True)
        return [_scene(s) for s in r.scenes]

    def versions(self, scene: Optional[str] = None,
                 timeout: Optional[float] = None) -> Versions:
        """Returns the weights versions, and the map versions of `scene` if given.

        Raises DcmError NOT_FOUND (field "scene") for a scene the server does not serve.
        """
        r = self._unary(self._admin.ListVersions, dcm_pb2.ListVersionsRequest(scene=scene or ""),
                        timeout, "ListVersions", admin=True)
        return Versions(weights=tuple(_version(v) for v in r.weights_versions),
                        maps=tuple(_version(v) for v in r.map_versions))

    def pin(self, scene: str, map_version: int, timeout: Optional[float] = None) -> Scene:
        """Serves exactly this loaded map version of `scene` (0 = unpin); returns the scene.

        Raises DcmError INVALID_ARGUMENT (scene, map_version), NOT_FOUND (unknown
        scene, version not loaded).
        """
        r = self._unary(self._admin.PinVersion,
                        dcm_pb2.PinVersionRequest(scene=scene,
                                                  map_version=_int("map_version", map_version)),
                        timeout, "PinVersion", admin=True)
        return _scene(r.scene)

    def rollback(self, scene: Optional[str] = None,
                 timeout: Optional[float] = None) -> List[Scene]:
        """Pins `scene` (every scene when None) to the loaded map version before the served one.

        Returns the scenes rolled back. Raises DcmError FAILED_PRECONDITION when
        the scene has no older loaded version, NOT_FOUND for an unknown scene.
        """
        r = self._unary(self._admin.Rollback, dcm_pb2.RollbackRequest(scene=scene or ""),
                        timeout, "Rollback", admin=True)
        return [_scene(s) for s in r.scenes]

    def reload(self, timeout: Optional[float] = None) -> ReloadResult:
        """Scans the store now; returns when the scan and its loads are done."""
        r = self._unary(self._admin.Reload, dcm_pb2.ReloadRequest(), timeout, "Reload",
                        admin=True)
        return ReloadResult(loaded=tuple(r.loaded), failed=tuple(r.failed))

    # -- grpc.health.v1 ----------------------------------------------------

    def health(self, scene: Optional[str] = None, timeout: Optional[float] = None) -> str:
        """Returns the health of the server (scene None) or of one scene.

        "SERVING" or "NOT_SERVING" (draining, or the scene has no ready
        version). Raises DcmError NOT_FOUND for a scene the server has never
        seen.
        """
        r = self._unary(self._health_check, _health_request(scene), timeout, "Health.Check")
        return health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)

    def watch_health(self, scene: Optional[str] = None,
                     timeout: Optional[float] = None) -> Iterator[str]:
        """Yields the health of the server or of one scene now and at every change.

        "SERVICE_UNKNOWN" for a scene not seen yet (it keeps watching: an
        uploaded scene turns "SERVING"). Runs until the caller stops iterating
        (closing the generator cancels the call), the deadline passes, or the
        server ends it (DcmError UNAVAILABLE when it shuts down).
        """
        call = self._health_watch(_health_request(scene), timeout=timeout)
        try:
            for r in call:
                yield health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)
        except grpc.RpcError as e:
            raise from_rpc_error(e, "Health.Watch") from None
        finally:
            call.cancel()

    # -- implementation ----------------------------------------------------

    def _unary(self, method: Callable[..., Any], request: Any, timeout: Optional[float],
               name: str, *, admin: bool = False, ids: Optional[Sequence[str]] = None,
               request_iterator: Optional[Callable[[], Iterator[Any]]] = None,
               scene: Optional[str] = None) -> Any:
        """Calls a unary (or client-streaming) method and converts its errors.

        A call about one scene names it in the x-dcm-scene header, which a
        router in front of scene shards matches (deploy/README.md).
        """
        kwargs: dict = {"timeout": self.timeout if timeout is None else timeout}
        metadata = tuple(self._admin_metadata) if admin else ()
        if scene and scene.isascii() and scene.isprintable():
            metadata += (("x-dcm-scene", scene),)
        if metadata:
            kwargs["metadata"] = metadata
        try:
            if request_iterator is not None:
                return method(request_iterator(), **kwargs)
            return method(request, **kwargs)
        except grpc.RpcError as e:
            raise from_rpc_error(e, name, ids) from None


def _retry_config(retries: int) -> str:
    services = ["dcm.v1.PredictionService", "dcm.v1.SceneAdminService", "grpc.health.v1.Health"]
    return json.dumps({"methodConfig": [{
        "name": [{"service": s} for s in services],
        "retryPolicy": {"maxAttempts": retries + 1, "initialBackoff": "0.05s",
                        "maxBackoff": "1s", "backoffMultiplier": 2,
                        "retryableStatusCodes": ["UNAVAILABLE"]}}]})


def _pem(value: Optional[Union[str, bytes]]) -> Optional[bytes]:
    if value is None or isinstance(value, bytes):
        return value
    with open(value, "rb") as f:
        return f.read()


def _read(value: PathOrBytes) -> bytes:
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value)
    with open(value, "rb") as f:
        return f.read()


def _int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError("%s: expected an int, got %r" % (name, value))
    return int(value)


def _units(units: str) -> int:
    try:
        return _UNITS[units]
    except (KeyError, TypeError):
        raise ValueError("units: expected 'pixels' or 'meters', got %r" % (units,)) from None


def _seed(seed: Optional[int]) -> int:
    if seed is None:
        return 0
    value = _int("seed", seed)
    if not 1 <= value < 2 ** 64:
        raise ValueError("seed: expected None (fresh noise) or 1..2**64-1, got %d "
                         "(0 would mean fresh noise)" % value)
    return value


def _tracks(tracks: Tracks) -> Tuple[Tuple[str, ...], List[np.ndarray]]:
    """Returns the agents' ids and their (T, 2) float64 observed tracks."""
    if isinstance(tracks, Mapping):
        ids, arrays = [], []
        for key, value in tracks.items():
            a = np.asarray(value, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != 2:
                raise ValueError("tracks[%r]: expected an array (T, 2) of (x, y), got shape %s"
                                 % (key, a.shape))
            ids.append(str(key))
            arrays.append(a)
        return tuple(ids), arrays
    a = np.asarray(tracks, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 2:
        raise ValueError("tracks: expected {agent_id: (T, 2)} or an array (agents, T, 2), "
                         "got shape %s" % (a.shape,))
    return tuple(str(i) for i in range(a.shape[0])), list(a)


def _positions(step: Any, index: int) -> Tuple[Tuple[str, ...], np.ndarray]:
    """Returns the ids and the (agents, 2) float64 positions of one stream step."""
    if isinstance(step, Mapping):
        ids = tuple(str(k) for k in step)
        a = (np.asarray([step[k] for k in step], dtype=np.float64).reshape(len(ids), -1)
             if ids else np.empty((0, 2)))
    else:
        a = np.asarray(step, dtype=np.float64)
        if a.ndim == 2:
            ids = tuple(str(i) for i in range(a.shape[0]))
        else:
            ids = ()
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError("steps[%d]: expected {agent_id: (x, y)} or an array (agents, 2), "
                         "got shape %s" % (index, a.shape))
    return ids, a


def _prediction(r: dcm_pb2.PredictResponse, num_samples: int) -> Prediction:
    agents = len(r.agents)
    samples = len(r.agents[0].samples) if agents else num_samples
    trajectories = np.array(
        [[[(p.x, p.y) for p in s.points] for s in a.samples] for a in r.agents],
        dtype=np.float64).reshape(agents, samples, r.pred_len, 2)
    return Prediction(trajectories=trajectories, agent_ids=tuple(a.id for a in r.agents),
                      scene=r.scene, units=_UNIT_NAMES.get(r.units, "pixels"),
                      weights_version=r.weights_version, map_version=r.map_version,
                      predictor=r.predictor, fallback=r.fallback, request_id=r.request_id,
                      obs_len=r.obs_len, pred_len=r.pred_len)


def _version(v: dcm_pb2.VersionStatus) -> Version:
    return Version(version=v.version, weights_version=v.weights_version, loaded=v.loaded,
                   serving=v.serving, error=v.error)


def _scene(s: dcm_pb2.SceneStatus) -> Scene:
    return Scene(name=s.scene, state=_LOAD_STATES.get(s.state, "UNSPECIFIED"),
                 weights_version=s.serving_weights_version, map_version=s.serving_map_version,
                 pinned_map_version=s.pinned_map_version,
                 map_versions=tuple(_version(v) for v in s.map_versions), height=s.height,
                 width=s.width, scale=s.scale, has_homography=s.has_homography)


def _health_request(scene: Optional[str]) -> health_pb2.HealthCheckRequest:
    return health_pb2.HealthCheckRequest(service="" if scene is None else "scene/" + scene)
