/* Flash-resident constant tables on the AVR, plain constants on the host. */
#ifndef RP_PGM_H
#define RP_PGM_H

#ifdef __AVR__
#include <avr/pgmspace.h>
#define RP_PROGMEM PROGMEM
#define rp_pgm_byte(p) pgm_read_byte(p)
#else
#define RP_PROGMEM
#define rp_pgm_byte(p) (*(p))
#endif

#endif
