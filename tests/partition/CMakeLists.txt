# --- Formats and I/O ---
mortar_add_gtest(NAME mesh_format_test SOURCES mesh_format_test.cc LIBS mortar_partition)

# --- Converters ---

# --- Landscape generator and mortar-mesh ---

# --- Partition pipeline (unit and MPI) ---
