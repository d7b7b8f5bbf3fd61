"""DcmError: the one exception type of dcm_client for refused calls."""
from __future__ import annotations

import re
from typing import Optional, Sequence

import grpc

# The server starts an error message with the request field it is about
# ("agents[1].observed: expected 10 points, got 3", "header.scene: ...",
# "num_samples: ...", "authorization: ..."); messages about no one field
# ("unknown scene 'x'", "prediction queue full ...") start otherwise.
_FIELD = re.compile(r"([A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*): ")
_AGENT = re.compile(r"agents\[(\d+)\]")


class DcmError(Exception):
    """A call that dcm-server (or gRPC, e.g. an unreachable address) refused.

    Attributes:
      code: the gRPC status code (grpc.StatusCode.INVALID_ARGUMENT, ...).
      message: the server's message, unchanged.
      field: the request field the message names ("agents[1].observed",
        "num_samples", "header.scene", "units", "authorization", ...), or None
        when it names none (unknown scene, full queue, connection errors).
      detail: the message without the leading "field: ".
      method: the RPC, e.g. "Predict".
      agent_id: for an error about agents[i] of a prediction, the caller's id
        of that agent; else None.
    """

    def __init__(self, code: grpc.StatusCode, message: str, method: str = "",
                 agent_id: Optional[str] = None) -> None:
        self.code = code
        self.message = message
        match = _FIELD.match(message)
        self.field: Optional[str] = match.group(1) if match else None
        self.detail = message[match.end():] if match else message
        self.method = method
        self.agent_id = agent_id
        super().__init__("%s%s: %s" % (method + ": " if method else "", code.name, message))

    @property
    def code_name(self) -> str:
        """The code's canonical name, e.g. "INVALID_ARGUMENT"."""
        return self.code.name

    def __reduce__(self):
        return (DcmError, (self.code, self.message, self.method, self.agent_id))


def from_rpc_error(error: grpc.RpcError, method: str,
                   agent_ids: Optional[Sequence[str]] = None) -> DcmError:
    """Converts a grpc.RpcError into a DcmError with the same code and message.

    agent_ids: the ids of the request's agents in order; when the message names
    agents[i], DcmError.agent_id is agent_ids[i].
    """
    code = (error.code() if hasattr(error, "code") else None) or grpc.StatusCode.UNKNOWN
    message = (error.details() if hasattr(error, "details") else None) or str(error)
    failed = DcmError(code, message, method)
    index = _AGENT.match(failed.field or "")
    if agent_ids is not None and index and int(index.group(1)) < len(agent_ids):
        failed.agent_id = agent_ids[int(index.group(1))]
    return failed
