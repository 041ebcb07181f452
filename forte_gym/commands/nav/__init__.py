"""The navigation benchmark behind ``forte-gym eval-nav`` (paper Sec. VI-C, Table I).

Methods come from the library's registry (``policies.registry``). ``protocol`` (scenarios, seed lists, what a
run folder fixes), ``episode`` (one episode -> one CSV row), ``runfolder`` (resumable
storage), ``backends`` (in-process, process pool, Ray), ``progress`` (tqdm with a per-method
ETA), ``report`` (summary.json, table.md) and ``plots`` (path PNGs, GIF clips).
"""
