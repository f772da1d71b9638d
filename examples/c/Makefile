# Build the PRM predictor against an export of python -m panto_casadi.export.
#   make                          generated code from ../../results/dsa150/c
#   make GEN=/path/to/export/c    any other export
#   make run                      build and run
GEN ?= ../../results/dsa150/c
CC ?= cc
CFLAGS ?= -O2 -std=c99 -pedantic -Wall -Wextra -Werror -Wno-unused-parameter
LDLIBS = -lm

predictor: predictor.c $(GEN)/prm.c $(GEN)/prm.h $(GEN)/prm_params.h
	$(CC) $(CFLAGS) -I$(GEN) -o $@ predictor.c $(GEN)/prm.c $(LDLIBS)

run: predictor
	./predictor

clean:
	rm -f predictor

.PHONY: run clean
