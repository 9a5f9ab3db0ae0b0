"""The clinician interface's records (SQLAlchemy ORM), in the same database and metadata as
the runtime's session store, so one file (or one PostgreSQL database) holds patients, accounts
and every recorded session."""

from __future__ import annotations

from typing import Any

from sqlalchemy import Boolean, Float, ForeignKey, Index, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from ..store import metadata

__all__ = ["LoginAttempt", "Patient", "User", "WebSession"]


class Base(DeclarativeBase):
    """ORM base sharing the session store's :data:`~imrac.store._schema.metadata`."""

    metadata = metadata


class Patient(Base):
    """A patient: body, range-of-motion limits (deg, at the edge), notes."""

    __tablename__ = "patients"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200))
    body_mass_kg: Mapped[float] = mapped_column(Float)
    thigh_length_m: Mapped[float] = mapped_column(Float)
    shank_length_m: Mapped[float] = mapped_column(Float)
    hip_min_deg: Mapped[float] = mapped_column(Float, default=-20.0)
    hip_max_deg: Mapped[float] = mapped_column(Float, default=100.0)
    knee_min_deg: Mapped[float] = mapped_column(Float, default=-5.0)
    knee_max_deg: Mapped[float] = mapped_column(Float, default=120.0)
    notes: Mapped[str] = mapped_column(Text, default="")
    archived: Mapped[bool] = mapped_column(Boolean, default=False)
    # The clinic's own identifiers: two patients may share a name, never a record number.
    # Nullable only for records made before they existed (a store's older patients).
    record_number: Mapped[str | None] = mapped_column(String(40), nullable=True)
    date_of_birth: Mapped[str | None] = mapped_column(String(10), nullable=True)  # ISO date

    __table_args__ = (Index("ix_patients_record_number", "record_number", unique=True),)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record."""
        return {
            c: getattr(self, c)
            for c in (
                "id", "name", "record_number", "date_of_birth", "body_mass_kg",
                "thigh_length_m", "shank_length_m", "hip_min_deg", "hip_max_deg",
                "knee_min_deg", "knee_max_deg", "notes", "archived",
            )
        }  # fmt: skip


class User(Base):
    """An account: a physiotherapist, or a patient linked to their record."""

    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    username: Mapped[str] = mapped_column(String(100), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(20))
    patient_id: Mapped[int | None] = mapped_column(ForeignKey("patients.id"), nullable=True)


class WebSession(Base):
    """A login: random token (the cookie), its CSRF token, expiry."""

    __tablename__ = "web_sessions"

    token: Mapped[str] = mapped_column(String(100), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    csrf: Mapped[str] = mapped_column(String(100))
    expires_at: Mapped[float] = mapped_column(Float)


class LoginAttempt(Base):
    """Failed logins, for rate limiting (by user name and client address)."""

    __tablename__ = "login_attempts"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    key: Mapped[str] = mapped_column(String(300), index=True)
    at: Mapped[float] = mapped_column(Float)


class Design(Base):
    """A controller file stored for a patient (``imrac design`` or designed here): its JSON
    text, as the file holds it, so the session that applies it runs exactly that."""

    __tablename__ = "designs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id"), index=True)
    created_at: Mapped[float] = mapped_column(Float)
    name: Mapped[str] = mapped_column(String(200), default="")
    spec: Mapped[str] = mapped_column(Text)
    models_digest: Mapped[str] = mapped_column(String(32))
