"""Independent reference models used only by the tests."""
