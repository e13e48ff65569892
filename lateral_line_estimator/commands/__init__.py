"""The command lines: the subcommands of ``lateral-line`` (``cli``) and ``virtual_stm32``."""
