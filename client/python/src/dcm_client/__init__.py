"""dcm_client: the Python client of dcm-server, the Deep Context Maps
pedestrian trajectory prediction service (proto/dcm/v1/dcm.proto).

    from dcm_client import Client
    client = Client("127.0.0.1:50051")
    p = client.predict("zara1", {"a": observed_xy}, samples=20, seed=7)
    p.trajectories          # numpy (agents, samples, pred_len, 2)
    p.weights_version, p.map_version

Every refused call raises DcmError (gRPC code, the field the server named,
its message). See client/python/README.md.
"""
try:
    from dcm_client._proto.dcm.v1 import dcm_pb2 as _generated  # noqa: F401
except ImportError as e:  # pragma: no cover - a source tree, not an install
    raise ImportError(
        "dcm_client: the generated gRPC stubs are missing (%s); install the package "
        "(python3 -m build --no-isolation client/python, then pip install the wheel) "
        "instead of importing it from the source tree" % e) from e

from dcm_client.client import UPLOAD_CHUNK_BYTES, Client
from dcm_client.errors import DcmError
from dcm_client.types import (Prediction, ReloadResult, Scene, ServerStatus,
                              StreamPrediction, Tls, UploadResult, Version,
                              Versions)

__version__ = "0.1.0"

__all__ = [
    "Client", "DcmError", "Prediction", "ReloadResult", "Scene", "ServerStatus",
    "StreamPrediction", "Tls", "UploadResult", "Version", "Versions",
    "UPLOAD_CHUNK_BYTES", "__version__",
]
