d2e_add_test(NAME corpus_profile_test SOURCES profile_test.cpp LIBS d2e_corpus LABELS corpus)
d2e_add_test(NAME corpus_player_test SOURCES player_test.cpp LIBS d2e_corpus LABELS corpus)
d2e_add_test(NAME corpus_inject_test SOURCES inject_test.cpp LIBS d2e_corpus LABELS corpus xvfb)
d2e_add_test(NAME corpus_check_test SOURCES check_test.cpp LIBS d2e_corpus LABELS corpus xvfb)
