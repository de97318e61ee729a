"""wcnav desktop application (PySide6 + pyqtgraph): thin views over wcnav_core objects."""
