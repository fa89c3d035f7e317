# tests for src/database
