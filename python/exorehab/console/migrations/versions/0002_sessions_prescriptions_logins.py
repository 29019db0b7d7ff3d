"""Login sessions, prescriptions, therapy sessions; the patient's robot.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"

STATUS = sa.Enum(
    "prepared", "starting", "running", "paused", "completed", "stopped", "estopped", "failed", "interrupted",
    name="session_status",
)  # fmt: skip


# PostgreSQL: the audit log's refusal raised with SQLSTATE 23001 (restrict_violation), an integrity error
# as SQLite's RAISE(ABORT) is, and TRUNCATE (which fires no row trigger) refused too.
POSTGRES_AUDIT = [
    """CREATE OR REPLACE FUNCTION audit_log_append_only() RETURNS trigger LANGUAGE plpgsql AS
       $$ BEGIN RAISE EXCEPTION 'audit_log is append-only' USING ERRCODE = 'restrict_violation'; END $$""",
    """CREATE TRIGGER audit_log_no_truncate BEFORE TRUNCATE ON audit_log
       FOR EACH STATEMENT EXECUTE FUNCTION audit_log_append_only()""",
]
POSTGRES_AUDIT_DOWN = [
    "DROP TRIGGER audit_log_no_truncate ON audit_log",
    """CREATE OR REPLACE FUNCTION audit_log_append_only() RETURNS trigger LANGUAGE plpgsql AS
       $$ BEGIN RAISE EXCEPTION 'audit_log is append-only'; END $$""",
]


def upgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        for sql in POSTGRES_AUDIT:
            op.execute(sql)
    with op.batch_alter_table("patients") as b:
        b.add_column(sa.Column("robot", sa.String(32), nullable=False, server_default="ets_marse"))
    op.create_table(
        "login_sessions",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("token_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("csrf", sa.String(64), nullable=False),
        sa.Column("user_id", sa.Integer, sa.ForeignKey("users.id", ondelete="CASCADE"), nullable=False, index=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_seen", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "prescriptions",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "patient_id", sa.Integer, sa.ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True
        ),
        sa.Column("exercise", sa.String(64), nullable=False),
        sa.Column("params", sa.JSON, nullable=False),
        sa.Column("created_by", sa.Integer, sa.ForeignKey("users.id"), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("active", sa.Boolean, nullable=False, server_default=sa.true()),
    )
    op.create_table(
        "therapy_sessions",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "patient_id", sa.Integer, sa.ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True
        ),
        sa.Column("prescription_id", sa.Integer, sa.ForeignKey("prescriptions.id", ondelete="SET NULL"), nullable=True),
        sa.Column("exercise", sa.String(64), nullable=False),
        sa.Column("params", sa.JSON, nullable=False),
        sa.Column("controller", sa.String(64), nullable=False),
        sa.Column("gains", sa.JSON, nullable=False),
        sa.Column("device", sa.String(128), nullable=False),
        sa.Column("limits", sa.JSON, nullable=False),
        sa.Column("status", STATUS, nullable=False, index=True),
        sa.Column("prepared_by", sa.Integer, sa.ForeignKey("users.id"), nullable=False),
        sa.Column("started_by", sa.Integer, sa.ForeignKey("users.id"), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("ended_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("recording", sa.String(255), nullable=True),
        sa.Column("fault", sa.String(64), nullable=True),
        sa.Column("message", sa.Text, nullable=False),
        sa.Column("metrics", sa.JSON, nullable=False),
        sa.Column("view_key", sa.String(64), nullable=True),
    )
    # The patient pages list sessions newest first.
    op.create_index("ix_therapy_sessions_patient_created", "therapy_sessions", ["patient_id", "created_at"])


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        for sql in POSTGRES_AUDIT_DOWN:
            op.execute(sql)
    op.drop_index("ix_therapy_sessions_patient_created", "therapy_sessions")
    op.drop_table("therapy_sessions")
    op.drop_table("prescriptions")
    op.drop_table("login_sessions")
    with op.batch_alter_table("patients") as b:
        b.drop_column("robot")
    if op.get_bind().dialect.name == "postgresql":
        STATUS.drop(op.get_bind())
