"""Outside client: read oilfilm's summary.parquet with Python polars and print the
candidate ids ranked by power saving (best first), one per line."""
import sys

import polars as pl

s = pl.read_parquet(sys.argv[1])
ranked = s.filter(pl.col("status") == "ok").sort("power_saving_w", descending=True)
for cid in ranked["candidate_id"].to_list():
    print(cid)
