"""The trial runtime the console drives, without Textual (an import-linter contract checks it).

``handle.TrialHandle`` is the surface of one running trial; ``live`` (a thread here),
``lab_client``/``lab_host`` (a child process) and ``scripted`` (a list of events) implement it;
``launcher.TrialLauncher`` picks one. What crosses between a trial and the console is the plain
records of ``protocol``.
"""
