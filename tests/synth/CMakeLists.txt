# tests for src/synth
