"""Participant pages."""

from django.urls import path

from studies import views

app_name = "studies"

urlpatterns = [
    path("", views.home, name="home"),
    path("s/<slug:slug>/", views.landing, name="landing"),
    path("s/<slug:slug>/start", views.start, name="start"),
    path("p/<str:token>/", views.session, name="session"),
    path("p/<str:token>/done", views.done, name="done"),
]
