# tests for src/controllers
