# owl view: the server's API on the real OWA recordings (../shared/testdata/owamcap, read in place),
# path rules, range requests, video conversion; and the page in a real headless Chromium.
d2e_add_test(NAME view_server_test SOURCES server_test.cpp view_test_util.cpp
             LIBS d2e_view d2e_owa d2e_media d2e_idm_core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
d2e_add_test(NAME view_browser_test SOURCES browser_test.cpp view_test_util.cpp
             LIBS d2e_view d2e_owa d2e_media d2e_idm_core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# Hostile and odd input (issue 28): one file as PATH, slow/oversized requests, FIFOs, limits.
d2e_add_test(NAME view_robustness_test SOURCES robustness_test.cpp view_test_util.cpp
             LIBS d2e_view d2e_owa d2e_media d2e_idm_core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# The first-hour defects (issue 27 item 4), in headless Chromium and with the owl program.
d2e_add_test(NAME view_first_hour_test SOURCES first_hour_test.cpp view_test_util.cpp
             LIBS d2e_view d2e_owa d2e_media d2e_idm_core PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# ViewFsl builds its dataset with `owl data events` and `owl data fsl`.
if(TARGET owl)
  add_dependencies(view_server_test owl)
  add_dependencies(view_robustness_test owl)
  add_dependencies(view_first_hour_test owl)
endif()
