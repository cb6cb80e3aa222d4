"""The MAVLink links (``mavlink``, its ``signing``)."""

from __future__ import annotations

from pydantic import Field, NonNegativeFloat, PositiveFloat, model_validator

from gcs.config.base import Strict
from gcs.config.limits import MAX_COMMAND_RETRIES, MAX_TELEMETRY_HZ

SIGNING_ENV = "GCS_SIGNING_KEY"  # the key's environment variable when the fleet file names none
MAX_KEY_FILE_BYTES = 4096  # a signing key file (a passphrase or 64 hex digits)


class SigningConfig(Strict):
    """MAVLink 2 signing (docs/safety.md). The key itself is never in the fleet file, the
    recording, the summary or a log: only where it is."""

    key_file: str | None = Field(
        default=None,
        description="file holding the key: 64 hex digits, or a passphrase whose SHA-256 is the key (as MAVProxy's)",
    )
    key_env: str | None = Field(default=None, description=f"environment variable holding it (default {SIGNING_ENV})")

    @model_validator(mode="after")
    def _one_source(self) -> SigningConfig:
        if self.key_file is not None and self.key_env is not None:
            raise ValueError("give the signing key by key_file or by key_env, not both")
        return self


class MavlinkConfig(Strict):
    telemetry_hz: PositiveFloat = Field(
        default=20.0, le=MAX_TELEMETRY_HZ, description="GLOBAL_POSITION_INT rate asked of each vehicle, Hz"
    )
    link_timeout_s: PositiveFloat = Field(default=3.0, description="silent this long: the UAV is lost")
    command_timeout_s: PositiveFloat = Field(default=1.0, description="wait for a COMMAND_ACK, then resend")
    command_retries: int = Field(
        default=3, ge=0, le=MAX_COMMAND_RETRIES, description="resends of an unacknowledged command"
    )
    ready_timeout_s: PositiveFloat = Field(default=180.0, description="give up if the fleet is not airborne by then")
    stream_before_offboard_s: NonNegativeFloat = Field(
        default=1.0, description="PX4: stream setpoints this long before asking for OFFBOARD"
    )
    signing: SigningConfig = SigningConfig()
