"""The studio's tables and API models, in SQLModel sets as the FastAPI template has them.

One module per concept: `library` (demos, tags, datasets), `jobs` (jobs and the policies
they train), `robots` (robot agents and their runs), `api` (the library's request and
answer models) and `common` (times, row ids and lengths they share). Import from here:
`from app.models import Demo`; this module's `__all__` is the public set.

Times are timezone-aware UTC. The schema itself is owned by the Alembic migrations in
`app/migrations`; a test checks that these models and the migrated database agree.
"""

from app.models.api import (
    BulkExcludeRequest,
    BulkResult,
    BulkTagRequest,
    DatasetList,
    DatasetPublic,
    DatasetVersionPublic,
    DemoList,
    DemoPublic,
    DemoUpdate,
    IsoDatetime,
    OutlierPeers,
    TagName,
)
from app.models.common import (
    MAX_ROW_ID,
    NOTES_MAX_LENGTH,
    TAG_MAX_LENGTH,
    TAGS_PER_DEMO_MAX,
    RequestModel,
    RowId,
    TextInJson,
    utc_now,
)
from app.models.jobs import (
    FINISHED_STATUSES,
    Job,
    JobKind,
    JobLog,
    JobMetric,
    JobPhase,
    JobPhaseName,
    JobStatus,
    Policy,
    PolicyLineage,
)
from app.models.library import (
    DEFAULT_SHOT,
    SHOT_MAX_LENGTH,
    Dataset,
    DatasetVersion,
    Demo,
    DemoCuration,
    DemoQuality,
    DemoSource,
    DemoStatus,
    DemoTagLink,
    ShotName,
    Tag,
)
from app.models.robots import ENDED_RUN_STATUSES, DeployState, Robot, RobotBackend, Run, RunStatus

__all__ = [
    "DEFAULT_SHOT",
    "ENDED_RUN_STATUSES",
    "FINISHED_STATUSES",
    "MAX_ROW_ID",
    "NOTES_MAX_LENGTH",
    "SHOT_MAX_LENGTH",
    "TAGS_PER_DEMO_MAX",
    "TAG_MAX_LENGTH",
    "BulkExcludeRequest",
    "BulkResult",
    "BulkTagRequest",
    "Dataset",
    "DatasetList",
    "DatasetPublic",
    "DatasetVersion",
    "DatasetVersionPublic",
    "Demo",
    "DemoCuration",
    "DemoList",
    "DemoPublic",
    "DemoQuality",
    "DemoSource",
    "DemoStatus",
    "DemoTagLink",
    "DemoUpdate",
    "DeployState",
    "IsoDatetime",
    "Job",
    "JobKind",
    "JobLog",
    "JobMetric",
    "JobPhase",
    "JobPhaseName",
    "JobStatus",
    "OutlierPeers",
    "Policy",
    "PolicyLineage",
    "RequestModel",
    "Robot",
    "RobotBackend",
    "RowId",
    "Run",
    "RunStatus",
    "ShotName",
    "Tag",
    "TagName",
    "TextInJson",
    "utc_now",
]
