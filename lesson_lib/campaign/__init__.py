"""Many throws: serial, worker processes or Dask; their summary and tables; the benchmark.  Lesson 07.

jobs       a campaign's throws as jobs, each with its own noise seed
journal    a campaign's records as JSON Lines, written as they finish: resumable after any kill
quantiles  exact percentiles of a stream too long to keep: counts by bin, one more pass
executors  one interface (``Executor.run``: jobs and a LoopConfig in, batches of records out),
           three executors: serial, worker processes, Dask
workers    the worker-process pool that survives a worker's death and stops on a signal
summary    ``CampaignSummary`` and ``CampaignResult``: a campaign in numbers (built as the records
           arrive, ``SummaryAccumulator``), its JSON streamed, and its table
tables     the comparison, degradation and catch tables: their rows and their Markdown
options    ``CampaignOptions``: how a campaign of either arm runs (workers or a Dask scheduler,
           resume, progress, signals), the options both journaled drivers take
run        ``run_campaign`` (in memory), ``run_journaled_campaign`` (in its journal; its arm-free
           part ``run_through_journal``), and the campaigns of each table; the progress shown
replays    recorded MPC problems re-solved: warm versus cold (lesson 06), the back-ends (bench)
bench      the benchmark command
free_time_sweeps  lesson 06's free-time against fixed-time sweeps, one row a throw (``free-time``)
sweeps     the lessons' sweeps (``python -m lesson_lib sweep NAME``), stored in data/, and read back
weighting  lesson 13's ablation: the stereo observations weighed by their covariances, or alike
space_campaign  campaigns of Panda throws (lesson 12), through the same journal: records, the summary
           against the all-knowing bound
space_bench  the Panda's loop against the planar arm's in one run (``bench --arm panda``)
space_tables  the Panda's ablation table: the same throws under each policy (``compare --arm panda``)
"""

from lesson_lib.campaign.executors import (
    DaskExecutor,
    Executor,
    PoolExecutor,
    SchedulerLost,
    SchedulerUnreachable,
    SerialExecutor,
    check_scheduler,
    executor_for,
    lost_record,
)
from lesson_lib.campaign.jobs import Job, chunks, episode_seed, iter_jobs, make_jobs
from lesson_lib.campaign.journal import CampaignKey, Journal, JournalError, journal_path, result_path
from lesson_lib.campaign.options import CampaignOptions
from lesson_lib.campaign.run import (
    JournaledCampaign,
    TenthsReport,
    catch_table,
    compare_policies,
    degradation_table,
    iter_campaign,
    run_campaign,
    run_journaled_campaign,
    world_of,
)
from lesson_lib.campaign.summary import (
    CampaignResult,
    CampaignSummary,
    CountStats,
    MissStats,
    SummaryAccumulator,
    TimeStats,
    campaign_json_chunks,
    format_summary,
    summarize,
)
from lesson_lib.campaign.tables import (
    CATCH_ROWS,
    CatchRow,
    PolicyRow,
    catch_row,
    degradation_configs,
    format_catch_table,
    format_comparison,
    format_degradation,
    markdown_table,
    policy_row,
)

__all__ = [
    "episode_seed",
    "Job",
    "iter_jobs",
    "make_jobs",
    "chunks",
    "Executor",
    "SerialExecutor",
    "PoolExecutor",
    "DaskExecutor",
    "executor_for",
    "iter_campaign",
    "lost_record",
    "SchedulerUnreachable",
    "SchedulerLost",
    "check_scheduler",
    "run_campaign",
    "run_journaled_campaign",
    "CampaignOptions",
    "JournaledCampaign",
    "TenthsReport",
    "CampaignKey",
    "Journal",
    "JournalError",
    "journal_path",
    "result_path",
    "SummaryAccumulator",
    "campaign_json_chunks",
    "world_of",
    "MissStats",
    "CountStats",
    "TimeStats",
    "CampaignSummary",
    "summarize",
    "markdown_table",
    "PolicyRow",
    "policy_row",
    "compare_policies",
    "format_comparison",
    "degradation_configs",
    "degradation_table",
    "format_degradation",
    "CatchRow",
    "CATCH_ROWS",
    "catch_row",
    "catch_table",
    "format_catch_table",
    "CampaignResult",
    "format_summary",
]
