# tests for src/image
