"""Raw test-day files to lake tables: readers, CAN decoding, alignment and fusion."""
