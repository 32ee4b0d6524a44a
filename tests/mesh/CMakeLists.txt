# --- mortar_mesh: the format, the converters, the generator, validation and mortar-mesh ---
mortar_add_gtest(NAME mesh_format_test SOURCES mesh_format_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME convert_obj_test SOURCES convert_obj_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME convert_ply_test SOURCES convert_ply_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME convert_stl_test SOURCES convert_stl_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME convert_test SOURCES convert_test.cc LIBS mortar_mesh)
# Debian's assimp-testmodels (installed by deploy/install-deps.sh --tests): every OBJ, PLY, STL.
mortar_add_gtest(NAME assimp_models_test SOURCES assimp_models_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME landscape_test SOURCES landscape_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME mesh_validate_test SOURCES mesh_validate_test.cc LIBS mortar_mesh)
mortar_add_gtest(NAME mortar_mesh_tool_test SOURCES mortar_mesh_tool_test.cc
                 LIBS mortar_mesh nlohmann_json::nlohmann_json)
add_dependencies(mortar_mesh_tool_test mortar-mesh)
