"""Recording of a run: an append-only MCAP file (mcap_writer), its reader that
says what a killed run truncated (mcap_reader), the Zenoh side that records a
run (run_recorder) and the CSV export (export_csv). docs/recording_format.md
describes the file."""
