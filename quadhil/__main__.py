from quadhil.cli import entry

entry()
