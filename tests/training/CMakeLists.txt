# tests for src/training
