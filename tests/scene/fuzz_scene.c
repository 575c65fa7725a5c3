/*
 * Fuzz target for the scene parser: any input is parsed without crashing or
 * leaking, and an accepted scene's canonical JSON parses back to itself.
 *
 * A clang build defines `fuzz_scene` (libFuzzer, not built by default):
 *   CC=clang meson setup build-fuzz -Db_sanitize=address,undefined -Db_lundef=false
 *   ninja -C build-fuzz tests/scene/fuzz_scene
 *   build-fuzz/tests/scene/fuzz_scene -max_total_time=60 -max_len=4000 CORPUS_DIR scenes/
 * Without libFuzzer the same file is a replay driver (main below) that runs
 * the target on the files given; the test suite replays scenes/ with it.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tissued/scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    if (!text)
        return 0;
    memcpy(text, data, size);
    text[size] = '\0';
    td_scene sc, again;
    td_error err = {0};
    if (td_scene_parse(text, &sc, &err) == TD_OK) {
        if (td_scene_parse(sc.json, &again, &err) != TD_OK) {
            fprintf(stderr, "canonical JSON rejected: %s\n%s\n", err.msg, sc.json);
            abort();
        }
        if (strcmp(again.json, sc.json) != 0) {
            fprintf(stderr, "canonical JSON not stable:\n%s\n%s\n", sc.json, again.json);
            abort();
        }
        td_scene_free(&again);
        td_scene_free(&sc);
    } else if (err.code != TD_ERR_INVALID || err.msg[0] == '\0') {
        fprintf(stderr, "rejected without a message (code %d)\n", (int)err.code);
        abort();
    }
    free(text);
    return 0;
}

#ifndef TISSUED_LIBFUZZER
/* Replay: run the target on each file, and on each prefix of it (truncated JSON). */
int main(int argc, char **argv)
{
    int files = 0;
    for (int i = 1; i < argc; i++) {
        FILE *f = fopen(argv[i], "rb");
        if (!f) {
            fprintf(stderr, "%s: cannot open\n", argv[i]);
            return 1;
        }
        static uint8_t buf[1 << 20];
        size_t n = fread(buf, 1, sizeof buf, f);
        fclose(f);
        for (size_t k = 0; k <= n; k++)
            LLVMFuzzerTestOneInput(buf, k);
        files++;
    }
    printf("fuzz replay: %d file(s), every prefix, no failure\n", files);
    return 0;
}
#endif
