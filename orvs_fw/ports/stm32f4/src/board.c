#include "board.h"
#include "regs.h"

void orvs_gpio_mode(uint32_t port_base, uint32_t pin, orvs_gpio_mode_t mode, uint32_t af)
{
    uint32_t p2 = ORVS_POS(GPIO_MODER_MODER0) + pin * ORVS_GPIO_MODER_STRIDE;
    uint32_t m2 = ORVS_MSK(GPIO_MODER_MODER0) << (pin * ORVS_GPIO_MODER_STRIDE);
    if (mode == ORVS_GPIO_AF) {
        uint32_t afr_off = pin < 8u ? GPIO_AFRL_OFF : GPIO_AFRH_OFF;
        uint32_t sh = (pin & 7u) * ORVS_GPIO_AFR_STRIDE;
        uint32_t v = ORVS_REG(port_base, afr_off) & ~(ORVS_MSK(GPIO_AFRL_AFRL0) << sh);
        ORVS_REG(port_base, afr_off) = v | ((af & 0xFu) << sh);
    }
    /* Very high speed for SPI/USART edges (harmless for the rest). */
    uint32_t sp = ORVS_MSK(GPIO_OSPEEDR_OSPEEDR0) << (pin * ORVS_GPIO_MODER_STRIDE);
    ORVS_REG(port_base, GPIO_OSPEEDR_OFF) |= sp;
    ORVS_REG(port_base, GPIO_MODER_OFF) =
        (ORVS_REG(port_base, GPIO_MODER_OFF) & ~m2) | ((uint32_t)mode << p2);
}

void orvs_gpio_set(uint32_t port_base, uint32_t pin, int high)
{
    /* BSRR: atomic set/reset, no read-modify-write race with interrupts. */
    uint32_t bit = high ? ORVS_POS(GPIO_BSRR_BS0) + pin : ORVS_POS(GPIO_BSRR_BR0) + pin;
    ORVS_REG(port_base, GPIO_BSRR_OFF) = 1u << bit;
}

void orvs_board_init(void)
{
    ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF) |= ORVS_MSK(RCC_AHB1ENR_GPIOAEN) | ORVS_MSK(RCC_AHB1ENR_GPIODEN);
    (void)ORVS_REG(RCC_BASE, RCC_AHB1ENR_OFF);   /* RM0090: wait a cycle after enabling a clock */
    for (int led = ORVS_LED_GREEN; led <= ORVS_LED_BLUE; led++) {
        orvs_gpio_set(GPIOD_BASE, (uint32_t)led, 0);
        orvs_gpio_mode(GPIOD_BASE, (uint32_t)led, ORVS_GPIO_OUT, 0);
    }
    orvs_gpio_mode(GPIOA_BASE, ORVS_PIN_BUTTON, ORVS_GPIO_IN, 0);
}

void orvs_led(int led, int on)
{
    orvs_gpio_set(GPIOD_BASE, (uint32_t)led, on);
}

void orvs_led_toggle(int led)
{
    uint32_t bit = ORVS_POS(GPIO_ODR_ODR0) + (uint32_t)led;
    orvs_led(led, !((ORVS_REG(GPIOD_BASE, GPIO_ODR_OFF) >> bit) & 1u));
}

int orvs_button_pressed(void)
{
    uint32_t bit = ORVS_POS(GPIO_IDR_IDR0) + ORVS_PIN_BUTTON;
    return (int)((ORVS_REG(GPIOA_BASE, GPIO_IDR_OFF) >> bit) & 1u);
}
