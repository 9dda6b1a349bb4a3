"""What a run leaves behind: ``files`` (metrics.json, the series, comparison tables),
``figures`` (matplotlib figures) and ``recording`` (the Rerun recording and its blueprint)."""
