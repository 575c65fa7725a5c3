/*
 * The replay driver of a fuzz target built without libFuzzer: every prefix of each file
 * named on the command line goes through LLVMFuzzerTestOneInput (the meson suites run it).
 */
#ifndef TD_FUZZ_REPLAY_H
#define TD_FUZZ_REPLAY_H

#include <stdio.h>

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);

static int fuzz_replay_main(const char *name, int argc, char **argv)
{
    int n = 0;
    for (int i = 1; i < argc; i++) {
        FILE *f = fopen(argv[i], "rb");
        if (!f) {
            fprintf(stderr, "%s: cannot open %s\n", name, argv[i]);
            return 1;
        }
        static unsigned char buf[1 << 16];
        size_t len = fread(buf, 1, sizeof buf, f);
        fclose(f);
        for (size_t k = 0; k <= len; k++, n++)
            LLVMFuzzerTestOneInput(buf, k);
    }
    printf("%s: replayed %d inputs from %d files\n", name, n, argc - 1);
    return 0;
}

#endif
