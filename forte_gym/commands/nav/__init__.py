"""The navigation benchmark behind ``forte-gym eval-nav`` (paper Sec. VI-C, Table I).

Methods come from the library's registry (``policies.registry``). ``protocol`` (scenarios, seed lists, what a
run folder fixes), ``episode`` (one episode -> one CSV row), ``runfolder`` (resumable
storage), ``backends`` (in-process, process pool, Ray), ``progress`` (tqdm with a per-method
ETA), ``report`` (summary.json, table.md), ``plots`` (path PNGs, GIF clips), ``draws`` (several
draws pooled, paired tests) and ``blocks`` (the generated tables of Markdown files); ``forte-gym
nav-report`` (:mod:`forte_gym.commands.nav_report`) reads run folders through ``draws``.
"""
