"""tandem-sweep: one plan request varied over a grid of values (a workcell layout study),
every variant planned on Ray by the same plan() as POST /v1/plan, one Parquet row each.

spec (read and checked) -> results (the Parquet rows, resumable) <- engine (Ray tasks, each
variant.plan_variant) -> figure (the feasibility / margin map)."""
